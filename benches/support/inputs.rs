//! Seeded inputs shared by the `maps` bench and the `maps_timing` example, so that both time the
//! same data (and the Python reference reads what the example writes).

use ndarray::Array2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use stemmark::geometry::Point;

/// Ground truth: a full-resolution frame, 50 SEPs, σ = 17 px.
pub const GT_WIDTH: usize = 1296;
pub const GT_HEIGHT: usize = 966;
pub const GT_SEPS: usize = 50;
pub const GT_SIGMA_PX: f64 = 17.0;

/// Extraction: a likelihood map at the network's resolution (the frame downsampled by 2) with
/// 50 Gaussian peaks of σ = 17 px and a little sensor-like noise.
pub const MAP_WIDTH: usize = 648;
pub const MAP_HEIGHT: usize = 483;
pub const MAP_PEAKS: usize = 50;
pub const MAP_SIGMA_PX: f64 = 17.0;
pub const MAP_NOISE_SD: f32 = 0.02;

/// `n` SEPs uniformly over a `width`×`height` image, from `seed`.
pub fn random_seps(width: usize, height: usize, n: usize, seed: u64) -> Vec<Point> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            Point::new(
                rng.random_range(0.0..width as f64),
                rng.random_range(0.0..height as f64),
            )
        })
        .collect()
}

/// The SEPs of the ground-truth bench.
pub fn gt_seps() -> Vec<Point> {
    random_seps(GT_WIDTH, GT_HEIGHT, GT_SEPS, 1)
}

/// The likelihood map of the extraction bench: a rendered ground truth plus Gaussian noise,
/// clamped to [0, 1].
pub fn likelihood_map() -> Array2<f32> {
    let peaks = random_seps(MAP_WIDTH, MAP_HEIGHT, MAP_PEAKS, 2);
    let mut map = stemmark::ground_truth::render(MAP_WIDTH, MAP_HEIGHT, &peaks, MAP_SIGMA_PX)
        .unwrap_or_else(|e| panic!("rendering the bench map: {e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noise = Normal::new(0.0f32, MAP_NOISE_SD).unwrap_or_else(|e| panic!("noise: {e}"));
    map.mapv_inplace(|v| (v + noise.sample(&mut rng)).clamp(0.0, 1.0));
    map
}
