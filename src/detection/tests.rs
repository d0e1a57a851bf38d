//! Unit tests of `detection`.

use super::*;
use ndarray::{Array2, array};

#[test]
fn otsu_of_two_values_is_the_first_bin_centre() {
    let values = [0.0f32, 0.0, 1.0, 1.0, 0.0];
    let t = otsu_threshold(&values).unwrap();
    assert_eq!(t, 1.0 / 512.0);
}

#[test]
fn otsu_picks_the_float32_argmax_like_scikit_image() {
    // Random values where the exact (f64) argmax is another bin: a run of empty bins has
    // equal between-class variances, and float32 rounding decides which one wins.
    let values = [
        0.9950288,
        0.805325,
        0.20552029,
        0.29732502,
        0.9178651,
        0.5822424,
        0.51821375,
        0.19147174,
        0.8907703,
        0.7003386,
        0.32891157,
        0.7471975,
        0.7410829,
        0.2766789,
        0.33998457,
        0.61609155,
        0.8119804,
        0.41338512,
        0.16869172,
        0.30332267,
        0.45507416,
        0.024830516,
        0.17775431,
        0.32247156,
        0.9879235,
        0.08744483,
        0.6398183,
        0.9743208,
        0.5426007,
    ];
    let t = otsu_threshold(&values).unwrap();
    // skimage.filters.threshold_otsu(np.array(values, dtype=np.float32))
    assert_eq!(t, 0.454_977_035_522_460_94);
}

#[test]
fn otsu_refusals() {
    assert_eq!(otsu_threshold(&[]), None);
    assert_eq!(otsu_threshold(&[0.3; 7]), None);
    assert_eq!(otsu_threshold(&[0.3, f32::NAN]), None);
    assert_eq!(otsu_threshold(&[0.3, f32::INFINITY]), None);
    assert_eq!(otsu_threshold(&[-3e38, 3e38]), None);
    // numpy.histogram: "Too many bins for data range".
    assert_eq!(otsu_threshold(&[1000.0, 1000.001]), None);
    assert_eq!(otsu_threshold(&[0.0, 1e-44]), None);
    assert!(otsu_threshold(&[1000.0, 1000.1]).is_some());
}

#[test]
fn histogram_is_closed_at_the_top() {
    let values = [0.0f32, 0.25, 0.5, 1.0];
    let h = OtsuHistogram::new(&values).unwrap();
    assert_eq!(h.counts.iter().sum::<u64>(), 4);
    assert_eq!(h.counts[0], 1);
    assert_eq!(h.counts[64], 1);
    assert_eq!(h.counts[128], 1);
    assert_eq!(h.counts[255], 1);
    assert_eq!(h.edges[0], 0.0);
    assert_eq!(h.edges[256], 1.0);
}

#[test]
fn diagonal_neighbours_join_and_order_is_first_pixel() {
    let map = array![
        [0.0f32, 0.0, 0.0, 0.0, 0.9],
        [0.0, 0.0, 0.0, 0.9, 0.0],
        [0.8, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0],
    ];
    let d = extract_seps(map.view()).unwrap();
    assert_eq!(d.len(), 2);
    assert_eq!(d[0].area_px, 2);
    assert!((d[0].position.x - 4.0).abs() < 1e-12);
    assert!((d[0].position.y - 1.0).abs() < 1e-12);
    assert!((d[0].score - 0.9).abs() < 1e-6);
    assert_eq!(d[1].position, Point::new(0.5, 2.5));
    assert_eq!(d[1].area_px, 1);
}

#[test]
fn u_shape_merges_into_one_component_ordered_by_its_first_pixel() {
    // Two arms that meet at the bottom, and a later blob whose first pixel comes before the
    // merge: labels must still come out in first-pixel order.
    let map = array![
        [1.0f32, 0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, 1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0, 0.0, 0.0],
    ];
    let d = extract_seps(map.view()).unwrap();
    assert_eq!(d.len(), 2);
    assert_eq!(d[0].area_px, 7);
    assert_eq!(d[1].area_px, 1);
    assert_eq!(d[1].position, Point::new(4.5, 1.5));
}

#[test]
fn constant_empty_and_non_finite_maps() {
    assert!(
        extract_seps(Array2::<f32>::zeros((4, 3)).view())
            .unwrap()
            .is_empty()
    );
    assert!(
        extract_seps(Array2::<f32>::zeros((0, 3)).view())
            .unwrap()
            .is_empty()
    );
    assert!(
        extract_seps(Array2::<f32>::zeros((3, 0)).view())
            .unwrap()
            .is_empty()
    );
    let mut map = Array2::<f32>::zeros((4, 3));
    map[[2, 1]] = f32::NAN;
    assert!(matches!(
        extract_seps(map.view()),
        Err(DetectionError::NonFiniteValue { row: 2, col: 1, .. })
    ));
    assert!(matches!(
        extract_seps_above(map.view(), 0.5),
        Err(DetectionError::NonFiniteValue { row: 2, col: 1, .. })
    ));
}

#[test]
fn negative_weights_fall_back_to_the_unweighted_centroid() {
    let map = array![[-1.0f32, -1.0, -1.0], [-1.0, -1.0, -1.0]];
    let d = extract_seps_above(map.view(), -2.0).unwrap();
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].position, Point::new(1.5, 1.0));
    assert_eq!(d[0].score, -1.0);
}

#[test]
fn transposed_views_are_read_in_logical_order() {
    let map = array![[0.0f32, 1.0], [0.0, 0.0], [0.0, 0.0]];
    let t = map.t();
    let d = extract_seps(t).unwrap();
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].position, Point::new(0.5, 1.5));
}

#[test]
fn full_resolution_positions_are_scaled() {
    let map = array![[0.0f32, 0.0], [0.0, 1.0]];
    let d = extract_seps_full_res(map.view(), 2.0).unwrap();
    assert_eq!(d[0].position, Point::new(3.0, 3.0));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            extract_seps_full_res(map.view(), bad),
            Err(DetectionError::InvalidFactor(_))
        ));
    }
}

#[test]
fn given_threshold_is_strict() {
    let map = array![[0.5f32, 0.25], [0.0, 1.0]];
    let d = extract_seps_above(map.view(), 0.5).unwrap();
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].area_px, 1);
    let d = extract_seps_above(map.view(), 0.499_999_999).unwrap();
    assert_eq!(d[0].area_px, 2);
    assert!(matches!(
        extract_seps_above(map.view(), f64::NAN),
        Err(DetectionError::InvalidThreshold(_))
    ));
}

mod proptests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::VecDeque;

    /// Values with many ties (a few levels) or spread out.
    fn value() -> impl Strategy<Value = f32> {
        prop_oneof![(0u8..5).prop_map(|k| f32::from(k) / 4.0), -1.0f32..2.0]
    }

    fn map() -> impl Strategy<Value = Array2<f32>> {
        (1usize..12, 1usize..12).prop_flat_map(|(h, w)| {
            prop::collection::vec(prop_oneof![Just(0.0f32), 0.0f32..1.0], h * w)
                .prop_map(move |v| Array2::from_shape_vec((h, w), v).unwrap())
        })
    }

    /// Otsu by exhaustive search, in f64: the between-class variance of every split of the
    /// same histogram.
    fn exhaustive_variances(h: &OtsuHistogram) -> Vec<f64> {
        (0..OTSU_BINS - 1)
            .map(|k| {
                let (low, high) = h.counts.split_at(k + 1);
                let centres = h.centres.map(f64::from);
                let w1: f64 = low.iter().map(|&c| c as f64).sum();
                let w2: f64 = high.iter().map(|&c| c as f64).sum();
                let s1: f64 = low.iter().zip(&centres).map(|(&c, x)| c as f64 * x).sum();
                let s2: f64 = high
                    .iter()
                    .zip(&centres[k + 1..])
                    .map(|(&c, x)| c as f64 * x)
                    .sum();
                let d = s1 / w1 - s2 / w2;
                w1 * w2 * d * d
            })
            .collect()
    }

    /// 8-connected components by breadth-first flood fill from each unvisited foreground
    /// pixel in row-major order, with their moments summed naively.
    fn flood_fill(map: &Array2<f32>, threshold: f64) -> Vec<(f64, f64, f64, usize)> {
        let (h, w) = map.dim();
        let fg = |i: usize, j: usize| f64::from(map[[i, j]]) > threshold;
        let mut seen = Array2::from_elem((h, w), false);
        let mut out = Vec::new();
        for i0 in 0..h {
            for j0 in 0..w {
                if seen[[i0, j0]] || !fg(i0, j0) {
                    continue;
                }
                seen[[i0, j0]] = true;
                let mut queue = VecDeque::from([(i0, j0)]);
                let (mut sv, mut sx, mut sy, mut n) = (0.0, 0.0, 0.0, 0);
                let (mut cx, mut cy) = (0.0, 0.0);
                while let Some((i, j)) = queue.pop_front() {
                    let v = f64::from(map[[i, j]]);
                    sv += v;
                    sx += v * (j as f64 + 0.5);
                    sy += v * (i as f64 + 0.5);
                    cx += j as f64 + 0.5;
                    cy += i as f64 + 0.5;
                    n += 1;
                    for di in -1i64..=1 {
                        for dj in -1i64..=1 {
                            let (ni, nj) = (i as i64 + di, j as i64 + dj);
                            if ni < 0 || nj < 0 || ni >= h as i64 || nj >= w as i64 {
                                continue;
                            }
                            let (ni, nj) = (ni as usize, nj as usize);
                            if !seen[[ni, nj]] && fg(ni, nj) {
                                seen[[ni, nj]] = true;
                                queue.push_back((ni, nj));
                            }
                        }
                    }
                }
                let n_f = n as f64;
                // The contract's fallback: a component whose values sum to ≤ 0 is placed at
                // its unweighted centroid.
                let (x, y) = if sv > 0.0 {
                    (sx / sv, sy / sv)
                } else {
                    (cx / n_f, cy / n_f)
                };
                out.push((x, y, sv / n_f, n));
            }
        }
        out
    }

    fn assert_same(found: &[Detection], want: &[(f64, f64, f64, usize)]) {
        assert_eq!(found.len(), want.len(), "{found:?} vs {want:?}");
        for (d, w) in found.iter().zip(want) {
            assert_eq!(d.area_px, w.3);
            assert!((d.position.x - w.0).abs() < 1e-9, "{d:?} vs {w:?}");
            assert!((d.position.y - w.1).abs() < 1e-9, "{d:?} vs {w:?}");
            assert!((d.score - w.2).abs() < 1e-9, "{d:?} vs {w:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        #[test]
        fn histogram_and_threshold_match_exhaustive_search(
            values in prop::collection::vec(value(), 1..200),
        ) {
            let Some(h) = OtsuHistogram::new(&values) else {
                // Constant, or too narrow for 256 distinct float32 edges.
                let min = values.iter().copied().fold(f32::INFINITY, f32::min);
                let max = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                prop_assert!(max - min <= 1e-4 * min.abs().max(max.abs()), "{} {}", min, max);
                return Ok(());
            };
            // Bins by linear search over the edges.
            let mut counts = [0u64; OTSU_BINS];
            for &v in &values {
                let k = (0..OTSU_BINS)
                    .find(|&k| v >= h.edges[k] && (v < h.edges[k + 1] || k == OTSU_BINS - 1))
                    .unwrap();
                counts[k] += 1;
            }
            prop_assert_eq!(counts, h.counts);
            let variances = exhaustive_variances(&h);
            let best = variances.iter().copied().fold(0.0, f64::max);
            let k = h.otsu_bin();
            prop_assert!(variances[k] >= best * (1.0 - 1e-4), "{} vs {}", variances[k], best);
            prop_assert_eq!(otsu_threshold(&values), Some(f64::from(h.centres[k])));
        }

        #[test]
        fn components_match_flood_fill(map in map()) {
            let found = extract_seps(map.view()).unwrap();
            match otsu_threshold(map.as_slice().unwrap()) {
                Some(t) => assert_same(&found, &flood_fill(&map, t)),
                None => prop_assert!(found.is_empty()),
            }
        }

        #[test]
        fn components_above_a_threshold_match_flood_fill(map in map(), t in -0.1f64..1.0) {
            // Negative thresholds make all-zero components, which take the fallback.
            let found = extract_seps_above(map.view(), t).unwrap();
            assert_same(&found, &flood_fill(&map, t));
        }
    }
}
