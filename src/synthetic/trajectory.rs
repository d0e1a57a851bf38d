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

/// How the errors of a run's recorded poses behave from frame to frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PoseErrors {
    /// Drawn anew for every frame.
    #[default]
    Independent,
    /// Correlated along the run, as GNSS fused with odometry gives: consecutive frames share
    /// most of their error, which drifts over tens of frames. Same distribution per frame.
    Correlated,
}

/// Correlated errors: the lag-one correlation of the error length's logarithm (an AR(1) process,
/// so the correlation falls to 1/e after 1/−ln 0.95 ≈ 20 frames, about 4 m of row).
pub const CORRELATED_LENGTH_RHO: f64 = 0.95;
/// Correlated errors: the standard deviation of the error direction's step from one frame to the
/// next (a random walk on the circle, which keeps the uniform direction uniform).
pub const CORRELATED_TURN_SIGMA_RAD: f64 = 0.15;

/// The log-normal error length's parameters: σ of its logarithm.
fn log_sigma() -> f64 {
    (POSE_ERROR_P95_M / POSE_ERROR_MEDIAN_M).ln() / Z95
}

/// The variance of one axis of a recorded position error, m²: half the mean squared length,
/// E[r²] / 2 = median² · exp(2σ²) / 2 for the log-normal length (the direction is uniform, so
/// the covariance is isotropic). The generator writes it as each pose's covariance.
pub fn pose_error_variance_m2() -> f64 {
    POSE_ERROR_MEDIAN_M.powi(2) * (2.0 * log_sigma().powi(2)).exp() / 2.0
}

/// One position error `(dx, dy)` in metres of a recorded pose.
///
/// The error's length is log-normal with exactly the median [`POSE_ERROR_MEDIAN_M`] and the 95th
/// percentile [`POSE_ERROR_P95_M`]; its direction is uniform. (A 2-D Gaussian cannot have both
/// figures: its 95th percentile is 2.08 times its median, the paper's 2.55.)
pub fn sample_pose_error<R: Rng + ?Sized>(rng: &mut R) -> (f64, f64) {
    let z: f64 = StandardNormal.sample(rng);
    let radius = POSE_ERROR_MEDIAN_M * (log_sigma() * z).exp();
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

/// `frames` position errors `(dx, dy)`, metres, correlated along the run: the length is
/// median · exp(σ a_k) with a_k a stationary AR(1) standard normal process of lag-one
/// correlation [`CORRELATED_LENGTH_RHO`], the direction a random walk on the circle from a
/// uniform start. Each error alone has the distribution of [`sample_pose_error`] exactly (the
/// AR(1) process is N(0, 1) at every step; a random walk keeps a uniform angle uniform).
pub fn correlated_pose_errors<R: Rng + ?Sized>(rng: &mut R, frames: usize) -> Vec<(f64, f64)> {
    let rho = CORRELATED_LENGTH_RHO;
    let innovation = (1.0 - rho * rho).sqrt();
    let mut a: f64 = StandardNormal.sample(rng);
    let mut angle = rng.random::<f64>() * std::f64::consts::TAU;
    let mut errors = Vec::with_capacity(frames);
    for k in 0..frames {
        if k > 0 {
            let n: f64 = StandardNormal.sample(rng);
            let turn: f64 = StandardNormal.sample(rng);
            a = rho * a + innovation * n;
            angle += turn * CORRELATED_TURN_SIGMA_RAD;
        }
        let radius = POSE_ERROR_MEDIAN_M * (log_sigma() * a).exp();
        errors.push((radius * angle.cos(), radius * angle.sin()));
    }
    errors
}

/// The poses a run records: the true ones plus position errors (independent per frame, or
/// correlated along the run) and an independent heading error.
pub(crate) fn recorded_path(run_seed: u64, truth: &[Pose], errors: PoseErrors) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(derive(run_seed, "recorded path", 0));
    let correlated = match errors {
        PoseErrors::Independent => None,
        PoseErrors::Correlated => {
            let mut rng = ChaCha8Rng::seed_from_u64(derive(run_seed, "correlated errors", 0));
            Some(correlated_pose_errors(&mut rng, truth.len()))
        }
    };
    truth
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let (dx, dy) = sample_pose_error(&mut rng);
            let (dx, dy) = correlated
                .as_ref()
                .and_then(|c| c.get(k).copied())
                .unwrap_or((dx, dy));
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
    fn correlated_errors_have_the_same_quantiles_and_drift_slowly() {
        // 400 runs of 500 frames: quantiles of every error, and how far consecutive ones differ.
        let mut r = Vec::new();
        let mut steps = Vec::new();
        for run in 0..400 {
            let mut rng = ChaCha8Rng::seed_from_u64(run);
            let e = correlated_pose_errors(&mut rng, 500);
            r.extend(e.iter().map(|(x, y)| x.hypot(*y)));
            steps.extend(
                e.windows(2)
                    .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)),
            );
        }
        r.sort_by(f64::total_cmp);
        steps.sort_by(f64::total_cmp);
        let q = |v: &[f64], p: f64| v[(p * v.len() as f64) as usize];
        assert!(
            (q(&r, 0.5) - POSE_ERROR_MEDIAN_M).abs() < 0.0001,
            "{}",
            q(&r, 0.5)
        );
        assert!(
            (q(&r, 0.95) - POSE_ERROR_P95_M).abs() < 0.0003,
            "{}",
            q(&r, 0.95)
        );
        // Consecutive frames differ by a fraction of the error (independent ones: about 4 mm).
        assert!(q(&steps, 0.5) < 0.001, "{}", q(&steps, 0.5));
        // The written covariance is the errors' own: E[r²] / 2 a axis.
        let mean_sq = r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64;
        assert!((mean_sq / 2.0 / pose_error_variance_m2() - 1.0).abs() < 0.03);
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
