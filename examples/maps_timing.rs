//! Per-call times of ground-truth rendering and SEP extraction on the bench inputs, for the
//! side-by-side comparison with `benches/reference_maps.py` (see `benches/README.md`).
//!
//! Usage: `cargo run --release --example maps_timing -- [DIR] [REPEATS]`. Writes the inputs
//! (`gt_input.json`, `map.npy`), this side's results (`gt.npy`, `detections.json`) and its
//! timings (`rust_timings.json`) to DIR (default `target/maps_timing`), and prints the timings.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ndarray_npy::write_npy;
use serde_json::json;
use stemmark::detection::extract_seps;
use stemmark::ground_truth::render;

#[path = "../benches/support/inputs.rs"]
mod inputs;

/// Best (smallest) wall time of `repeats` calls of `f`, after one warm-up call; as Python's
/// `min(timeit.repeat(f, number=1, repeat=repeats))`.
fn best_of<T>(repeats: usize, mut f: impl FnMut() -> T) -> Duration {
    std::hint::black_box(f());
    (0..repeats)
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            start.elapsed()
        })
        .min()
        .unwrap_or_default()
}

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "target/maps_timing".to_owned()),
    );
    let repeats: usize = match args.next() {
        Some(n) => n.parse().context("REPEATS must be a whole number")?,
        None => 100,
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;

    let seps = inputs::gt_seps();
    let (w, h, sigma) = (inputs::GT_WIDTH, inputs::GT_HEIGHT, inputs::GT_SIGMA_PX);
    let gt = render(w, h, &seps, sigma)?;
    let map = inputs::likelihood_map();
    let detections = extract_seps(map.view())?;

    let seps_xy: Vec<[f64; 2]> = seps.iter().map(|&p| p.into()).collect();
    let gt_input = json!({ "width": w, "height": h, "sigma": sigma, "seps": seps_xy });
    std::fs::write(
        dir.join("gt_input.json"),
        serde_json::to_vec_pretty(&gt_input)?,
    )?;
    write_npy(dir.join("gt.npy"), &gt).context("cannot write gt.npy")?;
    write_npy(dir.join("map.npy"), &map).context("cannot write map.npy")?;
    let seps_found: Vec<_> = detections
        .iter()
        .map(|d| json!({ "x": d.position.x, "y": d.position.y, "score": d.score }))
        .collect();
    std::fs::write(
        dir.join("detections.json"),
        serde_json::to_vec_pretty(&json!({ "seps": seps_found }))?,
    )?;

    let gt_time = best_of(repeats, || render(w, h, &seps, sigma));
    let detect_time = best_of(repeats, || extract_seps(map.view()));
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "rust  ground truth {w}x{h}, {} SEPs, sigma {sigma}: {:.3} ms/call (best of {repeats})",
        seps.len(),
        ms(gt_time)
    );
    println!(
        "rust  extraction {}x{}, {} peaks ({} SEPs found): {:.3} ms/call (best of {repeats})",
        map.ncols(),
        map.nrows(),
        inputs::MAP_PEAKS,
        detections.len(),
        ms(detect_time)
    );
    let timings = json!({
        "repeats": repeats,
        "ground_truth_ms": ms(gt_time),
        "extraction_ms": ms(detect_time),
    });
    std::fs::write(
        dir.join("rust_timings.json"),
        serde_json::to_vec_pretty(&timings)?,
    )?;
    println!("inputs, results and timings written to {}", dir.display());
    Ok(())
}
