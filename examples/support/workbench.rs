//! What the workbench timing examples share: stepping the real workbench until a condition
//! holds, and percentiles of the times measured.

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use stemmark::gui::Workbench;

/// Steps the UI until `done` holds (background threads need real time), at most `limit`.
pub fn wait_within(
    h: &mut Harness<'_, Workbench>,
    limit: Duration,
    done: impl Fn(&Workbench) -> bool,
) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(start.elapsed() < limit, "timed out after {limit:?}");
        h.step();
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The `p` quantile (0 to 1) of `v`, the nearest sample.
pub fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}
