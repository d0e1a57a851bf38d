//! Frames of a size other than the paper's camera (1296×966), odd in both directions, through
//! the real binary: ground truth, the training export, the built-in network and the evaluation.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::path::Path;

use assert_cmd::Command;
use serde_json::Value;
use stemmark::report::Report;
use stemmark::synthetic::{SynthConfig, generate_dataset};

const WIDTH: u32 = 1001;
const HEIGHT: u32 = 777;

fn stemmark() -> Command {
    Command::cargo_bin("stemmark").unwrap()
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The shape in the header of a `.npy` file, e.g. `(194, 258)`.
fn npy_shape(path: &Path) -> Vec<usize> {
    let bytes = std::fs::read(path).unwrap();
    let header = String::from_utf8_lossy(&bytes[10..bytes.len().min(256)]).into_owned();
    let start = header.find("'shape': (").unwrap() + "'shape': (".len();
    let end = start + header[start..].find(')').unwrap();
    header[start..end]
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().unwrap())
        .collect()
}

#[test]
fn odd_sized_frames_go_through_gt_export_predict_and_eval() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into(), "B-W5".into()],
        frames: 3,
        width: WIDTH,
        height: HEIGHT,
        fields: Default::default(),
        name: "odd-size".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &data, &|_, _| {}).unwrap();
    let arg = |p: &Path| p.to_str().unwrap().to_owned();

    // Ground truth at the dataset's downsampling (2): the map is the frame's size halved,
    // rounded down.
    let gt = tmp.path().join("gt");
    stemmark()
        .args(["gt", &arg(&data), "--out", &arg(&gt), "-q"])
        .assert()
        .success();
    let map = gt.join("A-W4").join("000000.npy");
    assert_eq!(
        npy_shape(&map),
        [(HEIGHT / 2) as usize, (WIDTH / 2) as usize]
    );

    // The export crops samples of the asked size from the odd-sized frames.
    let export = tmp.path().join("export");
    stemmark()
        .args([
            "export",
            &arg(&data),
            "--train",
            "A-W4",
            "--test",
            "B-W5",
            "--rotations",
            "2",
            "--mirrors",
            "1",
            "--crops",
            "1",
            "--crop-size",
            "96",
            "--out",
            &arg(&export),
            "-q",
        ])
        .assert()
        .success();
    let mut inputs = Vec::new();
    let mut pending = vec![export.clone()];
    while let Some(dir) = pending.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else if path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().ends_with(".input.npy"))
            {
                inputs.push(path);
            }
        }
    }
    assert!(!inputs.is_empty(), "no samples in {}", export.display());
    for input in &inputs {
        assert_eq!(npy_shape(input), [4, 96, 96], "{}", input.display());
    }

    // The built-in network pads the odd input to its stride and crops back: every SEP lies in
    // the frame, and the evaluation finds the plants.
    let pred = tmp.path().join("pred");
    stemmark()
        .args(["predict", &arg(&data), "--out", &arg(&pred), "-q"])
        .assert()
        .success();
    let file = pred.join("A-W4").join("000000.json");
    let p = read_json(&file);
    let seps = p["seps"].as_array().unwrap();
    assert!(!seps.is_empty(), "{p}");
    for s in seps {
        let (x, y) = (s["x"].as_f64().unwrap(), s["y"].as_f64().unwrap());
        assert!(
            (0.0..=f64::from(WIDTH)).contains(&x) && (0.0..=f64::from(HEIGHT)).contains(&y),
            "{s}"
        );
    }
    let report = tmp.path().join("report");
    stemmark()
        .args([
            "eval",
            &arg(&data),
            &arg(&pred),
            "--out",
            &arg(&report),
            "-q",
        ])
        .assert()
        .success();
    let r: Report = serde_json::from_value(read_json(&report.join("report.json"))).unwrap();
    let ap = r.overall.table.ap;
    println!("{WIDTH}×{HEIGHT}: AP {ap:.3}, {} SEPs", r.overall.n_gt);
    assert!(r.overall.n_gt >= 6, "{} SEPs", r.overall.n_gt);
    assert!(ap > 0.5, "AP {ap} at {WIDTH}×{HEIGHT}");
}
