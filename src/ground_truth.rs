//! Gaussian ground-truth likelihood maps rendered from SEPs (DESIGN §4.2).
//!
//! The value at pixel (row i, col j) is r = exp(−d² / (2σ²)), where d is the Euclidean distance
//! from the pixel centre (j + 0.5, i + 0.5) to the nearest SEP, in continuous coordinates.
//!
//! How it is computed: since exp is monotonic, r is the maximum over SEPs of
//! exp(−dx²/(2σ²)) · exp(−dy²/(2σ²)), a separable product. Each factor is below
//! [`CUTOFF`] once |dx| (or |dy|) exceeds [`CUTOFF_SIGMAS`]·σ, so each SEP only touches the
//! square window of pixels within that many sigmas, and inside it costs one multiply and one
//! max per pixel over two short precomputed rows of exponentials. The factors are rounded to
//! f32 before the product, so a value differs from the exact f64 formula by at most about
//! 2e-7 (three f32 roundings of a value ≤ 1), inside the 1e-6 the design allows.

use ndarray::Array2;

use crate::geometry::Point;

/// Values of the likelihood below this may be left at 0 (DESIGN §4.2).
pub const CUTOFF: f64 = 1e-7;

/// √(2·ln(1/[`CUTOFF`])): beyond this many sigmas from a SEP (along x or along y),
/// exp(−d²/(2σ²)) < [`CUTOFF`].
pub const CUTOFF_SIGMAS: f64 = 5.677_692_427_555_11;

/// Why a ground-truth map cannot be rendered.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GroundTruthError {
    #[error("sigma must be a finite number of pixels above 0, not {0}")]
    InvalidSigma(f64),
    #[error("SEP {index} has a coordinate that is not a finite number: ({x}, {y})")]
    NonFiniteSep { index: usize, x: f64, y: f64 },
    #[error("the downsampling factor must be at least 1, not 0")]
    ZeroFactor,
    #[error("a {width}×{height} map is too large to hold in memory")]
    TooLarge { width: usize, height: usize },
}

/// Renders the ground-truth likelihood map of `seps` (DESIGN §4.2): shape (height, width),
/// float32, values in [0, 1].
///
/// Contract:
/// - `seps` are the certain SEPs only, in pixels of this map; the caller leaves out the
///   uncertain ones. No SEP gives a map of zeros.
/// - SEPs outside the image still shape it near its border; their coordinates only need to be
///   finite.
/// - Values differ from the exact formula by at most 1e-6 (about 2e-7 in practice); values
///   below [`CUTOFF`] may be 0.
/// - A zero width or height gives an empty map.
///
/// Errors: `sigma_px` not finite or not above 0; a SEP with a non-finite coordinate; a map whose
/// size overflows memory addressing.
pub fn render(
    width: usize,
    height: usize,
    seps: &[Point],
    sigma_px: f64,
) -> Result<Array2<f32>, GroundTruthError> {
    if !(sigma_px.is_finite() && sigma_px > 0.0) {
        return Err(GroundTruthError::InvalidSigma(sigma_px));
    }
    if let Some((index, p)) = seps.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        return Err(GroundTruthError::NonFiniteSep {
            index,
            x: p.x,
            y: p.y,
        });
    }
    let len = width
        .checked_mul(height)
        .filter(|&n| n <= isize::MAX as usize / std::mem::size_of::<f32>())
        .ok_or(GroundTruthError::TooLarge { width, height })?;
    let mut data = vec![0.0f32; len];
    if len > 0 {
        let radius_px = CUTOFF_SIGMAS * sigma_px;
        let mut gx = Vec::new();
        let mut gy = Vec::new();
        for &sep in seps {
            let cols = factors(sep.x, sigma_px, radius_px, width, &mut gx);
            let rows = factors(sep.y, sigma_px, radius_px, height, &mut gy);
            if cols.is_empty() || rows.is_empty() {
                continue;
            }
            for (row_index, &fy) in rows.zip(gy.iter()) {
                if fy == 0.0 {
                    continue;
                }
                let start = row_index * width;
                let Some(row) = data.get_mut(start + cols.start..start + cols.end) else {
                    continue;
                };
                for (value, &fx) in row.iter_mut().zip(gx.iter()) {
                    *value = value.max(fx * fy);
                }
            }
        }
    }
    Array2::from_shape_vec((height, width), data)
        .map_err(|_| GroundTruthError::TooLarge { width, height })
}

/// The pixel indices (along one axis of length `n`) whose centres lie within `radius_px` of
/// `coord` (plus one pixel of margin on each side), clipped to the image, and the Gaussian
/// factor exp(−t²/2), t = (index + 0.5 − coord) / σ, of each of them in `out`.
fn factors(
    coord: f64,
    sigma_px: f64,
    radius_px: f64,
    n: usize,
    out: &mut Vec<f32>,
) -> std::ops::Range<usize> {
    let first = clamp_index((coord - 0.5 - radius_px).ceil() - 1.0, n);
    let end = clamp_index((coord - 0.5 + radius_px).floor() + 2.0, n);
    out.clear();
    if first >= end {
        return 0..0;
    }
    out.extend((first..end).map(|index| {
        // (d / σ)² rather than d² / σ²: stays finite-or-infinite (never NaN) for tiny sigmas.
        let t = (index as f64 + 0.5 - coord) / sigma_px;
        (-0.5 * t * t).exp() as f32
    }));
    first..end
}

/// An integral index as f64, clamped to [0, n] (infinities included).
fn clamp_index(index: f64, n: usize) -> usize {
    if index <= 0.0 {
        0
    } else if index >= n as f64 {
        n
    } else {
        index as usize
    }
}

/// Size (width, height) of a map downsampled by `factor`: (⌊W/k⌋, ⌊H/k⌋).
///
/// The same rule the export's area-average downsampling uses (DESIGN §4.5): a partial block of
/// pixels at the right or bottom border is dropped, so a downsampled pixel always averages
/// exactly k×k full-resolution pixels. A factor of 0 gives (0, 0).
pub fn downsampled_size(width: u32, height: u32, factor: u32) -> (usize, usize) {
    let w = width.checked_div(factor).unwrap_or(0);
    let h = height.checked_div(factor).unwrap_or(0);
    (w as usize, h as usize)
}

/// Renders the ground truth of a full-resolution frame at its size downsampled by `factor`
/// ([`downsampled_size`]).
///
/// The SEPs are given in full-resolution pixels and mapped to p / k (DESIGN §2); `sigma_px` is in
/// pixels of the downsampled map. Otherwise as [`render`]; a factor of 0 is an error.
pub fn render_downsampled(
    width: u32,
    height: u32,
    seps_full_res: &[Point],
    sigma_px: f64,
    factor: u32,
) -> Result<Array2<f32>, GroundTruthError> {
    if factor == 0 {
        return Err(GroundTruthError::ZeroFactor);
    }
    let (w, h) = downsampled_size(width, height, factor);
    let k = f64::from(factor);
    let seps: Vec<Point> = seps_full_res.iter().map(|p| p.downsampled(k)).collect();
    render(w, h, &seps, sigma_px)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact formula, brute force over all SEPs, in f64.
    fn exact(j: usize, i: usize, seps: &[Point], sigma: f64) -> f64 {
        let centre = Point::new(j as f64 + 0.5, i as f64 + 0.5);
        seps.iter()
            .map(|&p| (-centre.distance_squared(p) / (2.0 * sigma * sigma)).exp())
            .fold(0.0, f64::max)
    }

    #[test]
    fn cutoff_sigmas_matches_cutoff() {
        let expected = (2.0 * (1.0 / CUTOFF).ln()).sqrt();
        assert!((CUTOFF_SIGMAS - expected).abs() < 1e-6);
        assert!((-0.5 * CUTOFF_SIGMAS * CUTOFF_SIGMAS).exp() <= CUTOFF * (1.0 + 1e-6));
    }

    #[test]
    fn peak_on_a_pixel_centre_is_one() {
        let map = render(9, 7, &[Point::new(4.5, 3.5)], 2.0).unwrap();
        assert_eq!(map.dim(), (7, 9));
        assert_eq!(map[[3, 4]], 1.0);
        let neighbour = (-1.0f64 / 8.0).exp();
        assert!((f64::from(map[[3, 5]]) - neighbour).abs() < 1e-7);
        assert!((f64::from(map[[2, 4]]) - neighbour).abs() < 1e-7);
    }

    #[test]
    fn no_sep_gives_zeros_and_empty_sizes_work() {
        let map = render(5, 4, &[], 3.0).unwrap();
        assert_eq!(map.dim(), (4, 5));
        assert!(map.iter().all(|&v| v == 0.0));
        assert_eq!(
            render(0, 4, &[Point::new(1.0, 1.0)], 3.0).unwrap().dim(),
            (4, 0)
        );
        assert_eq!(
            render(3, 0, &[Point::new(1.0, 1.0)], 3.0).unwrap().dim(),
            (0, 3)
        );
    }

    #[test]
    fn refusals() {
        for sigma in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                render(4, 4, &[], sigma),
                Err(GroundTruthError::InvalidSigma(_))
            ));
        }
        let seps = [Point::new(1.0, 1.0), Point::new(f64::NAN, 2.0)];
        assert!(matches!(
            render(4, 4, &seps, 2.0),
            Err(GroundTruthError::NonFiniteSep { index: 1, .. })
        ));
        assert_eq!(
            render_downsampled(4, 4, &[], 2.0, 0),
            Err(GroundTruthError::ZeroFactor)
        );
        assert!(matches!(
            render(usize::MAX, 2, &[], 2.0),
            Err(GroundTruthError::TooLarge { .. })
        ));
    }

    #[test]
    fn far_and_extreme_seps_do_not_break_it() {
        let seps = [
            Point::new(1e300, -1e300),
            Point::new(-1e6, 3.0),
            Point::new(2.5, 1.5),
        ];
        let map = render(6, 4, &seps, 1.0).unwrap();
        for ((i, j), &v) in map.indexed_iter() {
            assert!((f64::from(v) - exact(j, i, &seps, 1.0)).abs() <= 1e-6);
        }
        // A tiny sigma: only a pixel whose centre is the SEP itself is lit.
        let map = render(4, 4, &[Point::new(1.5, 2.5)], 1e-300).unwrap();
        assert_eq!(map[[2, 1]], 1.0);
        assert_eq!(map.iter().filter(|&&v| v != 0.0).count(), 1);
        // A huge sigma: flat ones.
        let map = render(4, 4, &[Point::new(1.5, 2.5)], 1e300).unwrap();
        assert!(map.iter().all(|&v| v == 1.0));
    }

    #[test]
    fn downsampled_size_floors() {
        assert_eq!(downsampled_size(1296, 966, 2), (648, 483));
        assert_eq!(downsampled_size(1297, 967, 2), (648, 483));
        assert_eq!(downsampled_size(5, 3, 4), (1, 0));
        assert_eq!(downsampled_size(5, 3, 1), (5, 3));
        assert_eq!(downsampled_size(5, 3, 0), (0, 0));
    }

    #[test]
    fn downsampled_render_maps_seps_by_the_factor() {
        let seps = [Point::new(9.0, 7.0), Point::new(-4.0, 30.0)];
        let map = render_downsampled(21, 15, &seps, 1.5, 2).unwrap();
        assert_eq!(map.dim(), (7, 10));
        let half: Vec<Point> = seps
            .iter()
            .map(|p| Point::new(p.x / 2.0, p.y / 2.0))
            .collect();
        for ((i, j), &v) in map.indexed_iter() {
            assert!((f64::from(v) - exact(j, i, &half, 1.5)).abs() <= 1e-6);
        }
    }

    mod proptests {
        use super::*;
        use proptest::prelude::*;

        fn sep() -> impl Strategy<Value = Point> {
            (-15.0f64..45.0, -15.0f64..45.0).prop_map(|(x, y)| Point::new(x, y))
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(96))]

            /// Against the exact formula, brute force over all SEPs per pixel.
            #[test]
            fn matches_brute_force(
                width in 0usize..32,
                height in 0usize..32,
                seps in prop::collection::vec(sep(), 0..6),
                sigma in 0.2f64..12.0,
            ) {
                let map = render(width, height, &seps, sigma).unwrap();
                prop_assert_eq!(map.dim(), (height, width));
                for ((i, j), &v) in map.indexed_iter() {
                    let want = exact(j, i, &seps, sigma);
                    let got = f64::from(v);
                    prop_assert!((got - want).abs() <= 1e-6, "({}, {}): {} vs {}", i, j, got, want);
                    prop_assert!(got != 0.0 || want < CUTOFF, "({}, {}) cut at {}", i, j, want);
                }
            }
        }
    }
}
