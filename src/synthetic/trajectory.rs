//! Camera poses along a crop row: the true path of a run and the noisy poses it records.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::hash::derive;

/// A camera pose in the field's local metric frame (DESIGN §4.6): position in metres, yaw in
/// radians. A nadir camera with this pose sees image point (u, v) at ground point
/// (x, y) + R(yaw)·((u − c_x)·h/f_x, (v − c_y)·h/f_y).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// Median of the recorded position error (the paper's GNSS figure: 50 % of errors under 3.1 mm).
pub const POSE_ERROR_MEDIAN_M: f64 = 0.0031;
/// 95th percentile of the recorded position error (95 % of errors under 7.9 mm).
pub const POSE_ERROR_P95_M: f64 = 0.0079;
/// Standard deviation of the recorded yaw error.
pub const YAW_ERROR_SIGMA_RAD: f64 = 0.0015;

/// The standard normal quantile at 0.95.
const Z95: f64 = 1.644_853_626_951_472_2;

/// One position error `(dx, dy)` in metres of a recorded pose.
///
/// The error's length is log-normal with exactly the median [`POSE_ERROR_MEDIAN_M`] and the 95th
/// percentile [`POSE_ERROR_P95_M`]; its direction is uniform. (A 2-D Gaussian cannot have both
/// figures: its 95th percentile is 2.08 times its median, the paper's 2.55.)
pub fn sample_pose_error<R: Rng + ?Sized>(rng: &mut R) -> (f64, f64) {
    let log_sigma = (POSE_ERROR_P95_M / POSE_ERROR_MEDIAN_M).ln() / Z95;
    let z: f64 = StandardNormal.sample(rng);
    let radius = POSE_ERROR_MEDIAN_M * (log_sigma * z).exp();
    let angle = rng.random::<f64>() * std::f64::consts::TAU;
    (radius * angle.cos(), radius * angle.sin())
}

/// The true path of one run: `frames` poses along the row (+x), `step_m` apart on average, with
/// a small lateral and heading wander (first-order autoregressive, so it is smooth).
pub(crate) fn true_path(run_seed: u64, frames: usize, step_m: f64) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(derive(run_seed, "true path", 0));
    let mut normal = move |sigma: f64| -> f64 {
        let z: f64 = StandardNormal.sample(&mut rng);
        z * sigma
    };
    let mut x = 0.01 * normal(1.0).abs();
    let mut y = normal(0.006);
    let mut yaw = normal(0.006);
    let mut poses = Vec::with_capacity(frames);
    for k in 0..frames {
        if k > 0 {
            x += step_m * (1.0 + normal(0.03));
            y = 0.85 * y + normal(0.002);
            yaw = 0.85 * yaw + normal(0.002);
        }
        poses.push(Pose {
            x_m: x,
            y_m: y,
            yaw_rad: yaw,
        });
    }
    poses
}

/// The poses a run records: the true ones plus independent errors per frame.
pub(crate) fn recorded_path(run_seed: u64, truth: &[Pose]) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(derive(run_seed, "recorded path", 0));
    truth
        .iter()
        .map(|p| {
            let (dx, dy) = sample_pose_error(&mut rng);
            let z: f64 = StandardNormal.sample(&mut rng);
            Pose {
                x_m: p.x_m + dx,
                y_m: p.y_m + dy,
                yaw_rad: p.yaw_rad + z * YAW_ERROR_SIGMA_RAD,
            }
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn error_quantiles_match_the_paper() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut r: Vec<f64> = (0..40_000)
            .map(|_| {
                let (dx, dy) = sample_pose_error(&mut rng);
                dx.hypot(dy)
            })
            .collect();
        r.sort_by(f64::total_cmp);
        let q = |p: f64| r[(p * r.len() as f64) as usize];
        assert!((q(0.5) - POSE_ERROR_MEDIAN_M).abs() < 0.0001, "{}", q(0.5));
        assert!((q(0.95) - POSE_ERROR_P95_M).abs() < 0.0003, "{}", q(0.95));
    }

    #[test]
    fn path_moves_along_the_row() {
        let p = true_path(3, 10, 0.2);
        assert_eq!(p.len(), 10);
        for w in p.windows(2) {
            let dx = w[1].x_m - w[0].x_m;
            assert!(dx > 0.15 && dx < 0.25, "{dx}");
            assert!(w[1].y_m.abs() < 0.05 && w[1].yaw_rad.abs() < 0.05);
        }
    }
}
