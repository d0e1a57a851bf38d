//! The ground-truth overlay of the frame being annotated: the likelihood map of its certain SEPs
//! (DESIGN §4.2), at full or reduced resolution for live updates while a slider moves.
//!
//! Two ways: [`overlay_likelihood`] renders the map (`crate::ground_truth::render`, whose cost
//! grows with the number of SEPs times σ²); [`OverlayDistances`] keeps the squared distance of
//! every pixel to the nearest SEP, computed once per change of the SEPs, so that a σ change costs
//! one exponential per pixel, whatever σ and however many SEPs.

use ndarray::Array2;
use rayon::prelude::*;

use crate::dataset::{DatasetMeta, FrameAnnotation};
use crate::geometry::Point;
use crate::ground_truth::{GroundTruthError, render};

/// The overlay's default σ in full-resolution pixels: the dataset's σ, which is given at the
/// network's input resolution, times the network's downsampling factor (17 px × 2 = 34 px).
pub fn default_overlay_sigma_px(meta: &DatasetMeta) -> f64 {
    meta.default_sigma_px * f64::from(meta.network_downsample.max(1))
}

/// The likelihood map of `ann`'s certain SEPs for σ = `sigma_px` full-resolution pixels,
/// computed on the frame downsampled by `downsample` (1: full resolution; 0 counts as 1).
///
/// The map has ⌈width / k⌉ × ⌈height / k⌉ pixels; its pixel (i, j) covers the full-resolution
/// pixels [j·k, (j+1)·k) × [i·k, (i+1)·k), SEPs are mapped to p / k and σ to σ / k (DESIGN §2),
/// so the map is the full-resolution one sampled at the centres of k×k blocks. Uncertain plants
/// are left out. Errors as [`render`]'s (σ not finite or not above 0).
pub fn overlay_likelihood(
    ann: &FrameAnnotation,
    sigma_px: f64,
    downsample: usize,
) -> Result<Array2<f32>, GroundTruthError> {
    let k = downsample.max(1);
    let width = (ann.image.width as usize).div_ceil(k);
    let height = (ann.image.height as usize).div_ceil(k);
    let factor = k as f64;
    let seps: Vec<_> = ann
        .certain_seps()
        .into_iter()
        .map(|p| p.downsampled(factor))
        .collect();
    render(width, height, &seps, sigma_px / factor)
}

/// The squared distance from each pixel centre of a (downsampled) frame to the nearest certain
/// SEP, from which the likelihood map of any σ follows.
#[derive(Clone, Debug, PartialEq)]
pub struct OverlayDistances {
    downsample: usize,
    width: usize,
    height: usize,
    /// Row-major, in squared pixels of this map; infinite where there is no SEP at all.
    d2: Vec<f32>,
}

impl OverlayDistances {
    /// The distances for `ann`'s certain SEPs on the frame downsampled by `downsample` (the map
    /// [`overlay_likelihood`] would render: same size, same pixel centres). SEPs with a
    /// non-finite coordinate are left out.
    ///
    /// Exact (up to rounding) and in O(height × (width + SEPs)): per pixel row, the squared
    /// distance as a function of x is the lower envelope of one parabola per SEP, which the
    /// Felzenszwalb–Huttenlocher sweep finds for centres at any real position.
    pub fn new(ann: &FrameAnnotation, downsample: usize) -> Self {
        Self::from_seps(
            ann.image.width,
            ann.image.height,
            &ann.certain_seps(),
            downsample,
        )
    }

    /// The distances for `seps` (full-resolution pixels, certain ones only) on a `width` ×
    /// `height` frame downsampled by `downsample`: what [`Self::new`] computes from an
    /// annotation.
    pub fn from_seps(width: u32, height: u32, seps: &[Point], downsample: usize) -> Self {
        let k = downsample.max(1);
        let width = (width as usize).div_ceil(k);
        let height = (height as usize).div_ceil(k);
        let factor = k as f64;
        let mut seps: Vec<(f64, f64)> = seps
            .iter()
            .filter(|p| p.is_finite())
            .map(|p| {
                let p = p.downsampled(factor);
                (p.x, p.y)
            })
            .collect();
        seps.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        // SEPs sharing an x form one parabola per row (the nearest of them in y).
        let mut columns: Vec<(f64, Vec<f64>)> = Vec::new();
        for (x, y) in seps {
            match columns.last_mut() {
                Some((cx, ys)) if *cx == x => ys.push(y),
                _ => columns.push((x, vec![y])),
            }
        }
        let mut d2 = vec![f32::INFINITY; width * height];
        if !columns.is_empty() && width > 0 {
            d2.par_chunks_mut(width)
                .enumerate()
                .for_each(|(row, out)| lower_envelope_row(&columns, row as f64 + 0.5, out));
        }
        Self {
            downsample: k,
            width,
            height,
            d2,
        }
    }

    /// The likelihood map for σ = `sigma_px` full-resolution pixels (σ / k on this map), as
    /// [`overlay_likelihood`] gives it (to within 1e-6). A σ that is not finite and above 0
    /// gives `None`.
    pub fn likelihood(&self, sigma_px: f64) -> Option<Array2<f32>> {
        if !(sigma_px.is_finite() && sigma_px > 0.0) {
            return None;
        }
        let sigma = sigma_px / self.downsample as f64;
        let scale = (-1.0 / (2.0 * sigma * sigma)) as f32;
        // In f32: the exponent's relative error (~6e-8) moves a value r by at most
        // r·|exponent|·6e-8 ≤ 3e-8. Exponents below ln(1e-7) give values the design lets be 0.
        let cutoff = (crate::ground_truth::CUTOFF as f32).ln();
        let values: Vec<f32> = self
            .d2
            .par_iter()
            .map(|&d2| {
                let exponent = d2 * scale;
                if exponent < cutoff {
                    0.0
                } else {
                    exponent.exp()
                }
            })
            .collect();
        Array2::from_shape_vec((self.height, self.width), values).ok()
    }

    /// The map's (height, width).
    pub fn dim(&self) -> (usize, usize) {
        (self.height, self.width)
    }
}

/// Squared distances from the pixel centres (j + 0.5, y) of one row to the nearest SEP: the
/// lower envelope of the parabolas (x − cx)² + min over the column's ys of (y − sy)², one per
/// distinct SEP x (`columns` sorted by x).
fn lower_envelope_row(columns: &[(f64, Vec<f64>)], y: f64, out: &mut [f32]) {
    let offset = |ys: &[f64]| {
        ys.iter()
            .map(|sy| (y - sy).powi(2))
            .fold(f64::INFINITY, f64::min)
    };
    let parabolas: Vec<(f64, f64)> = columns.iter().map(|(x, ys)| (*x, offset(ys))).collect();
    // `hull[i]` is the parabola that is lowest on (bounds[i], bounds[i + 1]).
    let mut hull: Vec<usize> = Vec::with_capacity(parabolas.len());
    let mut bounds: Vec<f64> = Vec::with_capacity(parabolas.len() + 1);
    for (q, &(xq, fq)) in parabolas.iter().enumerate() {
        loop {
            let Some(&top) = hull.last() else {
                hull.push(q);
                bounds.push(f64::NEG_INFINITY);
                break;
            };
            let (xt, ft) = parabolas[top];
            // Where parabola q starts to be lower than the top one (xq > xt, sorted, distinct).
            let s = ((fq + xq * xq) - (ft + xt * xt)) / (2.0 * (xq - xt));
            if bounds.last().is_some_and(|&b| s <= b) {
                hull.pop();
                bounds.pop();
                continue;
            }
            hull.push(q);
            bounds.push(s);
            break;
        }
    }
    let mut i = 0;
    for (j, d2) in out.iter_mut().enumerate() {
        let x = j as f64 + 0.5;
        while i + 1 < hull.len() && bounds[i + 1] < x {
            i += 1;
        }
        let (cx, f) = parabolas[hull[i]];
        *d2 = ((x - cx).powi(2) + f) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{ImageSize, Plant};
    use crate::geometry::Point;

    #[test]
    fn half_resolution_samples_the_full_map_at_block_centres() {
        let mut ann = FrameAnnotation::new(ImageSize {
            width: 41,
            height: 30,
        });
        ann.plants
            .push(Plant::point(1, "sugar_beet", Point::new(10.3, 12.7)));
        let mut uncertain = Plant::point(2, "sugar_beet", Point::new(30.0, 5.0));
        uncertain.uncertain = true;
        ann.plants.push(uncertain);
        let full = overlay_likelihood(&ann, 6.0, 1).expect("map");
        let half = overlay_likelihood(&ann, 6.0, 2).expect("map");
        assert_eq!(full.dim(), (30, 41));
        assert_eq!(half.dim(), (15, 21));
        // Block (i, j) of the half map is centred at full-resolution (2j + 1, 2i + 1).
        for ((i, j), &v) in half.indexed_iter() {
            let (x, y) = (2.0 * j as f64 + 1.0, 2.0 * i as f64 + 1.0);
            let d2 = (x - 10.3).powi(2) + (y - 12.7).powi(2);
            let expected = (-d2 / (2.0 * 36.0)).exp();
            assert!((f64::from(v) - expected).abs() < 1e-6, "({i}, {j})");
        }
        // The uncertain plant does not shape the map (it would give about 1 at its pixel).
        assert!(full[[4, 30]] < 0.01);
        assert!(overlay_likelihood(&ann, 0.0, 1).is_err());
    }

    #[test]
    fn distances_give_the_rendered_map_for_any_sigma() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for case in 0..6 {
            let mut ann = FrameAnnotation::new(ImageSize {
                width: 97,
                height: 61,
            });
            let n = [0, 1, 2, 7, 40, 120][case];
            for id in 0..n {
                // Some outside the frame, some sharing an x or a position.
                let (x, y) = if id % 9 == 8 {
                    let p = &ann.plants[0];
                    (p.sep[0], p.sep[1] + (id % 2) as f64 * 7.0)
                } else {
                    (
                        rng.random_range(-10.0..107.0),
                        rng.random_range(-10.0..71.0),
                    )
                };
                ann.plants
                    .push(Plant::point(id + 1, "sugar_beet", Point::new(x, y)));
            }
            for downsample in [1, 2, 3] {
                let distances = OverlayDistances::new(&ann, downsample);
                for sigma in [0.7, 5.0, 34.0, 120.0] {
                    let fast = distances.likelihood(sigma).expect("map");
                    let rendered = overlay_likelihood(&ann, sigma, downsample).expect("map");
                    assert_eq!(fast.dim(), rendered.dim());
                    let worst = fast
                        .iter()
                        .zip(rendered.iter())
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0f32, f32::max);
                    assert!(
                        worst <= 1e-6,
                        "{n} SEPs, 1/{downsample}, σ {sigma}: {worst}"
                    );
                }
            }
        }
        let empty = FrameAnnotation::new(ImageSize {
            width: 4,
            height: 3,
        });
        let map = OverlayDistances::new(&empty, 1)
            .likelihood(3.0)
            .expect("map");
        assert!(map.iter().all(|&v| v == 0.0));
        assert!(OverlayDistances::new(&empty, 1).likelihood(0.0).is_none());
    }

    #[test]
    fn default_sigma_is_at_full_resolution() {
        assert_eq!(default_overlay_sigma_px(&DatasetMeta::new("x")), 34.0);
    }
}
