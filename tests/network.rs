//! The network layer on real files: the model contract refuses each bad model of
//! `tests/bad/models/` with a message saying what is wrong; frames of any size run (or are
//! refused clearly); the built-in model finds the plants of generated frames; `stemmark predict`
//! through the real binary writes what `stemmark eval` scores.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use predicates::prelude::*;
use stemmark::dataset::{Dataset, FrameImage, load_frame_image};
use stemmark::detection::Detection;
use stemmark::evaluation::{FrameInput, evaluate};
use stemmark::network::{Network, NetworkError};

/// Least AP at 12 mm the built-in model must reach on the demo's frames: below its held-out
/// figures in the README's model card (A-W4 0.893, B-W5 0.817, C-W8 0.941 on unseen fields).
const AP_FLOOR: f64 = 0.8;
/// The demo dataset's seed (the built-in model trained on seed 101 and never saw it).
const DEMO_SEED: u64 = 2017;

fn stemmark() -> Command {
    Command::cargo_bin("stemmark").unwrap()
}

fn bad_model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/bad/models")
        .join(name)
}

#[test]
fn models_that_break_the_contract_are_refused_saying_why() {
    let cases = [
        ("empty.onnx", "not an ONNX model (the file is empty)"),
        ("not_onnx.onnx", "not an ONNX model"),
        ("truncated.onnx", "not an ONNX model"),
        ("three_channels.onnx", "its input has 3 channels"),
        ("fixed_size.onnx", "its input has a fixed size of 64×64 px"),
        ("two_outputs.onnx", "it has 2 outputs"),
        ("two_output_channels.onnx", "its output is [1, 2, 32, 32]"),
        (
            "half_size_output.onnx",
            "its output is [1, 1, 16, 16] for a [1, 4, 32, 32] input",
        ),
        (
            "no_sigmoid.onnx",
            "its output must be a likelihood in [0, 1]",
        ),
        (
            "int64_output.onnx",
            "its output holds integers, not float32 likelihoods",
        ),
        // Its trial run would need a terabyte: the engine's allocation fails inside it.
        (
            "huge_intermediate.onnx",
            "the inference engine failed on a [1, 4, 32, 32] input (32×32 px after \
             downsampling): failed to allocate",
        ),
    ];
    for (name, expected) in cases {
        let path = bad_model(name);
        let err = Network::load(&path).expect_err(name);
        let message = err.to_string();
        assert!(
            message.contains(expected),
            "{name}: {message:?} lacks {expected:?}"
        );
        assert!(
            message.contains(&path.display().to_string()),
            "{name}: {message:?} does not name the file"
        );
    }
    let missing = bad_model("no_such_model.onnx");
    assert!(matches!(
        Network::load(&missing),
        Err(NetworkError::Io { .. })
    ));
}

/// A frame of `width`×`height` px with a gradient, 8-bit.
fn gradient_frame(width: u32, height: u32) -> FrameImage {
    let n = (width * height) as usize;
    let rgb = (0..3 * n).map(|i| (i % 251) as u16).collect();
    let nir = (0..n).map(|i| (i % 241) as u16).collect();
    FrameImage {
        width,
        height,
        bit_depth: 8,
        rgb,
        nir,
        source_depth: [8; 2],
    }
}

#[test]
fn frames_of_any_size_run_or_are_refused_clearly() {
    let network = Network::load(&bad_model("tiny_valid.onnx")).unwrap();
    assert_eq!(network.info().downsample, 2);
    let err = network.predict_frame(&gradient_frame(1, 1)).unwrap_err();
    assert!(err.to_string().contains("1×1 px, too small"), "{err}");
    for (w, h) in [(2, 2), (37, 23), (1296, 966), (5000, 5000)] {
        let prediction = network.predict_frame(&gradient_frame(w, h)).unwrap();
        assert_eq!(
            prediction.map.dim(),
            (h as usize / 2, w as usize / 2),
            "{w}×{h}"
        );
        assert!(prediction.map.iter().all(|v| (0.0..=1.0).contains(v)));
    }
}

/// A generated dataset of `frames` frames per sequence, in `dir`.
fn synth(dir: &Path, sequences: &str, frames: usize, seed: u64) {
    stemmark()
        .args(["synth", "--sequences", sequences, "--frames"])
        .arg(frames.to_string())
        .args(["--seed", &seed.to_string(), "--out"])
        .arg(dir)
        .assert()
        .success();
}

#[test]
fn the_built_in_model_finds_the_plants_of_generated_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    // The demo's early field with few weeds and its late one.
    synth(&data, "A-W4,D-W8", 3, DEMO_SEED);
    let dataset = Dataset::open(&data).unwrap();
    let network = Network::builtin().unwrap();
    let mut frames = Vec::new();
    for (seq, frame) in dataset
        .sequences
        .iter()
        .flat_map(|seq| seq.frames.iter().map(move |frame| (seq, frame)))
    {
        let image = load_frame_image(frame).unwrap();
        let prediction = network.predict_frame(&image).unwrap();
        let annotation = dataset.load_annotation(seq, frame).unwrap();
        frames.push(FrameInput {
            gt: annotation.certain_seps(),
            uncertain: annotation.uncertain_seps(),
            detections: prediction.seps.iter().map(Detection::scored_sep).collect(),
        });
    }
    // At the table threshold, 12 mm (40 px at 0.3 mm/px).
    let result = evaluate(&frames, 40.0).unwrap();
    assert!(result.n_gt > 0);
    assert!(
        result.ap >= AP_FLOOR,
        "AP {:.3} at 12 mm ({} TP, {} FP, {} FN)",
        result.ap,
        result.tp,
        result.fp,
        result.fn_count
    );
}

/// The least median, over a frame's annotated SEPs, of the map's maximum within 2σ of each: the
/// output is a likelihood that peaks near 1 where the ground truth does (DESIGN §6). An earlier
/// built-in model capped every peak at 0.1997 (its head could not exceed sigmoid of its bias).
const PEAK_MEDIAN_FLOOR: f32 = 0.6;
/// The most pixels a frame's map may hold at its maximum: single-pixel maxima, no plateau (that
/// model's peaks were plateaus of 4,667–21,645 pixels at exactly its cap).
const PLATEAU_CEILING: usize = 50;

#[test]
fn the_built_in_model_peaks_near_one_at_annotated_seps_with_no_plateau() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    // Two frames of a weed-heavy field the model never saw (the demo's seed).
    synth(&data, "B-W5", 2, DEMO_SEED);
    let dataset = Dataset::open(&data).unwrap();
    let network = Network::builtin().unwrap();
    let sigma = network
        .info()
        .sigma_px
        .expect("the built-in model states its sigma");
    let reach = 2.0 * sigma;
    let seq = &dataset.sequences[0];
    let mut peaks: Vec<f32> = Vec::new();
    for frame in &seq.frames {
        let image = load_frame_image(frame).unwrap();
        let prediction = network.predict_frame(&image).unwrap();
        let map = &prediction.map;
        let down = f64::from(prediction.downsample);
        for sep in dataset.load_annotation(seq, frame).unwrap().certain_seps() {
            let (cx, cy) = (sep.x / down, sep.y / down);
            let mut best = 0.0f32;
            for ((r, c), &v) in map.indexed_iter() {
                let (dx, dy) = (c as f64 + 0.5 - cx, r as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= reach * reach {
                    best = best.max(v);
                }
            }
            peaks.push(best);
        }
        let max = map.iter().copied().fold(f32::MIN, f32::max);
        let at_max = map.iter().filter(|&&v| v == max).count();
        assert!(
            at_max <= PLATEAU_CEILING,
            "frame {}: {at_max} of the map's {} pixels are at its maximum {max}",
            frame.name,
            map.len()
        );
    }
    assert!(peaks.len() >= 5, "{} SEPs", peaks.len());
    peaks.sort_by(f32::total_cmp);
    let median = peaks[peaks.len() / 2];
    assert!(
        median >= PEAK_MEDIAN_FLOOR,
        "median map maximum within 2σ of the {} annotated SEPs is {median:.4} (all: {peaks:?})",
        peaks.len()
    );
}

#[test]
fn predict_writes_what_eval_scores() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    synth(&data, "C-W6", 2, DEMO_SEED);
    let pred = tmp.path().join("pred");
    stemmark()
        .arg("predict")
        .arg(&data)
        .args(["--save-maps", "--out"])
        .arg(&pred)
        .assert()
        .success()
        .stdout(predicate::str::contains("the built-in model"));
    let dataset = Dataset::open(&data).unwrap();
    for frame in &dataset.sequences[0].frames {
        let json = pred.join("C-W6").join(format!("{}.json", frame.name));
        let predictions = stemmark::dataset::load_predictions(&json).unwrap();
        assert_eq!(predictions.downsample, 2.0);
        let map =
            stemmark::map_io::read_map(&pred.join("C-W6").join(format!("{}.npy", frame.name)))
                .unwrap();
        assert_eq!(map.dim(), (483, 648));
    }
    // A rerun into the same folder is allowed.
    stemmark()
        .arg("predict")
        .arg(&data)
        .arg("--out")
        .arg(&pred)
        .assert()
        .success();
    let report = tmp.path().join("report");
    stemmark()
        .arg("eval")
        .arg(&data)
        .arg(&pred)
        .arg("--out")
        .arg(&report)
        .assert()
        .success();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report.join("report.json")).unwrap()).unwrap();
    let ap = json["sequences"][0]["table"]["ap"]
        .as_f64()
        .unwrap_or_else(|| panic!("{json:#}"));
    assert!(ap >= AP_FLOOR, "AP at the table threshold {ap}");
}

#[test]
fn predict_refuses_a_bad_model_and_a_frame_without_nir_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    support::blank_dataset(&data, "blank", &["0001", "0002"], 64, 48);
    stemmark()
        .arg("predict")
        .arg(&data)
        .arg("--model")
        .arg(bad_model("three_channels.onnx"))
        .arg("--out")
        .arg(tmp.path().join("p1"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("its input has 3 channels"))
        .stderr(predicate::str::contains("three_channels.onnx"));
    // A model whose intermediate tensor cannot be allocated: the error, without the engine's
    // panic and backtrace before it.
    stemmark()
        .arg("predict")
        .arg(&data)
        .arg("--model")
        .arg(bad_model("huge_intermediate.onnx"))
        .arg("--out")
        .arg(tmp.path().join("p0"))
        .env("RUST_BACKTRACE", "1")
        .assert()
        .code(2)
        .stderr(predicate::str::contains("failed to allocate"))
        .stderr(predicate::str::contains("huge_intermediate.onnx"))
        .stderr(predicate::str::contains("panicked").not())
        .stderr(predicate::str::contains("stack backtrace").not());
    let nir = data.join("sequences/A-W4/nir/0002.png");
    std::fs::remove_file(&nir).unwrap();
    stemmark()
        .arg("predict")
        .arg(&data)
        .arg("--model")
        .arg(bad_model("tiny_valid.onnx"))
        .arg("--out")
        .arg(tmp.path().join("p2"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("0002.png"));
}

#[test]
fn predict_on_onnxruntime_says_what_is_wrong_with_the_library_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    support::blank_dataset(&data, "blank", &["0001"], 64, 48);
    let not_a_library = tmp.path().join("libonnxruntime.so");
    std::fs::write(&not_a_library, b"not a shared library").unwrap();
    let out = tmp.path().join("pred");
    let expected = if cfg!(feature = "onnxruntime") {
        "cannot run the model on onnxruntime"
    } else {
        "built without onnxruntime support"
    };
    stemmark()
        .arg("predict")
        .arg(&data)
        .arg("--onnxruntime")
        .arg(&not_a_library)
        .arg("--out")
        .arg(&out)
        .env_remove("STEMMARK_ONNXRUNTIME")
        .assert()
        .code(2)
        .stderr(predicate::str::contains(expected))
        .stderr(predicate::str::contains("libonnxruntime.so"));
    assert!(!out.join("A-W4").exists());
}

/// A model that downsamples by 1024 loads (its metadata is in range) but no field frame is that
/// large: each frame is refused naming the model and its downsampling, never a bare size error.
#[test]
fn a_frame_too_small_for_the_model_names_the_model() {
    let path = bad_model("downsample_1024.onnx");
    let network = Network::load(&path).unwrap();
    let err = network
        .predict_frame(&gradient_frame(480, 320))
        .unwrap_err();
    let message = err.to_string();
    assert!(
        message.contains("downsampling by 1024 (the model's stemmark.downsample)")
            && message.contains(&path.display().to_string()),
        "{message}"
    );
}
