//! The ground-truth overlay of the frame being annotated: the likelihood map of its certain SEPs
//! (DESIGN §4.2), at full or reduced resolution for live updates while a slider moves.

use ndarray::Array2;

use crate::dataset::{DatasetMeta, FrameAnnotation};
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
    fn default_sigma_is_at_full_resolution() {
        assert_eq!(default_overlay_sigma_px(&DatasetMeta::new("x")), 34.0);
    }
}
