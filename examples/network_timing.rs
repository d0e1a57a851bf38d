//! Times an ONNX likelihood model on tract, for the side-by-side comparison with onnxruntime
//! (`benches/reference_network.py`) and for choosing the built-in architecture.
//!
//! ```sh
//! cargo run --release --example network_timing -- [MODEL.onnx] [RUNS] [THREADS]
//! ```
//!
//! Without a model it times the built-in one. Prints the best and median time of RUNS
//! inferences (after one warm-up) on a 4×512×512 input and on a whole 1296×966 frame (648×483
//! after downsampling, padded to the stride), and the frame from pixels to SEPs.

use std::time::Instant;

use stemmark::network::Network;

#[path = "../benches/support/network_input.rs"]
mod network_input;

fn stats(mut times: Vec<f64>) -> (f64, f64) {
    times.sort_by(f64::total_cmp);
    let best = times.first().copied().unwrap_or(f64::NAN);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    (best, median)
}

fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, f64) {
    let _ = f();
    let times = (0..runs)
        .map(|_| {
            let start = Instant::now();
            let _ = std::hint::black_box(f());
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    stats(times)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut network = match args.first().filter(|a| a.as_str() != "builtin") {
        Some(path) => Network::load(std::path::Path::new(path))?,
        None => Network::builtin()?,
    };
    let runs: usize = args.get(1).and_then(|r| r.parse().ok()).unwrap_or(10);
    if let Some(threads) = args.get(2).and_then(|t| t.parse().ok()) {
        network.set_threads(threads)?;
    }
    // STEMMARK_ONNXRUNTIME=LIB (with --features onnxruntime) times onnxruntime instead of tract.
    network.use_onnxruntime_from_env()?;
    let input = network_input::ramp(512);
    let (best, median) = time(runs, || network.infer(&input));
    println!(
        "{} on {}: {} threads; infer 4x512x512: best {best:.1} ms, median {median:.1} ms ({:.1}/s)",
        network.origin(),
        network.engine(),
        network.threads(),
        1e3 / median
    );
    let image = network_input::demo_frame()
        .ok_or_else(|| anyhow::anyhow!("cannot render a synthetic frame"))?;
    let prepared = network.prepare(&image)?;
    let (best, median) = time(runs, || network.infer(&prepared));
    println!("infer 4x483x648 (padded): best {best:.1} ms, median {median:.1} ms");
    let (best, median) = time(runs, || network.predict_frame(&image));
    println!(
        "frame 1296x966 to SEPs: best {best:.1} ms, median {median:.1} ms ({:.1}/s)",
        1e3 / median
    );
    Ok(())
}
