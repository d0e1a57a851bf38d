//! The real binary, end to end: synth → validate → gt → detect → eval, refusals, and the
//! bad-input corpus through `stemmark validate`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use predicates::prelude::*;

fn stemmark() -> Command {
    Command::cargo_bin("stemmark").unwrap()
}

/// Every file under `dir` with its bytes, to prove a command changed nothing.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, out);
            } else {
                out.insert(path.clone(), std::fs::read(&path).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, &mut out);
    out
}

#[test]
fn every_subcommand_has_help() {
    stemmark().arg("--help").assert().success();
    for sub in [
        "validate",
        "synth",
        "gt",
        "detect",
        "predict",
        "eval",
        "demo",
        "landmarks",
        "compare-maps",
    ] {
        stemmark()
            .args([sub, "--help"])
            .assert()
            .success()
            .stdout(predicate::str::contains("Usage"));
    }
}

#[test]
fn round_trip_gt_detect_eval_on_a_synthetic_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    stemmark()
        .args([
            "synth",
            "--frames",
            "2",
            "--sequences",
            "A-W4,B-W7",
            "--seed",
            "7",
            "--out",
        ])
        .arg(&data)
        .assert()
        .success();
    stemmark().arg("validate").arg(&data).assert().success();

    let gt = tmp.path().join("gt");
    stemmark()
        .args(["gt", "--preview", "--out"])
        .arg(&gt)
        .arg(&data)
        .assert()
        .success();
    let maps: Vec<_> = std::fs::read_dir(gt.join("A-W4")).unwrap().collect();
    assert_eq!(maps.len(), 4, "2 maps and 2 previews");

    let pred = tmp.path().join("pred");
    stemmark()
        .arg("detect")
        .arg(&gt)
        .arg("--out")
        .arg(&pred)
        .assert()
        .success();
    assert!(pred.join("B-W7").is_dir());

    let report_dir = tmp.path().join("report");
    stemmark()
        .arg("eval")
        .arg(&data)
        .arg(&pred)
        .arg("--out")
        .arg(&report_dir)
        .assert()
        .success();
    for name in [
        "report.json",
        "report.csv",
        "pr_curves.png",
        "pr_curves.svg",
    ] {
        assert!(report_dir.join(name).is_file(), "{name}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report_dir.join("report.json")).unwrap())
            .unwrap();
    let ap = report["overall"]["table"]["ap"].as_f64().unwrap();
    assert!(ap >= 0.9, "AP of the ground truth against itself: {ap}");

    // A second eval into the same report folder is allowed (it is ours); a foreign folder is not.
    stemmark()
        .arg("eval")
        .arg(&data)
        .arg(&pred)
        .arg("--out")
        .arg(&report_dir)
        .assert()
        .success();
    let foreign = tmp.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("thesis.tex"), "precious").unwrap();
    let before = snapshot(&foreign);
    stemmark()
        .arg("gt")
        .arg(&data)
        .arg("--out")
        .arg(&foreign)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("not empty"));
    assert_eq!(before, snapshot(&foreign));

    stemmark()
        .arg("eval")
        .arg(&data)
        .arg(&pred)
        .args(["--sequence", "Z-W9", "--out"])
        .arg(tmp.path().join("r2"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("no sequence Z-W9"));
    stemmark()
        .arg("eval")
        .arg(&data)
        .arg(&pred)
        .args(["--thresholds", "abc", "--out"])
        .arg(tmp.path().join("r3"))
        .assert()
        .code(2);
}

#[test]
fn detect_refuses_bad_maps_without_writing() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("maps/A-W4");
    std::fs::create_dir_all(&seq).unwrap();
    std::fs::write(seq.join("000000.npy"), b"\x93NUMPY truncated").unwrap();
    let out = tmp.path().join("pred");
    stemmark()
        .arg("detect")
        .arg(tmp.path().join("maps"))
        .arg("--out")
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("000000.npy"));
    assert!(!out.join("A-W4/000000.json").exists());
}

#[test]
fn validate_reports_every_case_of_the_bad_input_corpus() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    let mut cases = 0;
    for entry in std::fs::read_dir(&corpus).unwrap() {
        let case = entry.unwrap().path();
        let expect = case.join("expect.txt");
        if !expect.is_file() {
            continue;
        }
        let before = snapshot(&case);
        let output = stemmark().arg("validate").arg(&case).output().unwrap();
        let stdout = String::from_utf8_lossy(&output.stdout);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(
            output.status.code(),
            Some(1),
            "{}: {stdout}{stderr}",
            case.display()
        );
        assert!(!stderr.contains("panicked"), "{}: {stderr}", case.display());
        for needle in std::fs::read_to_string(&expect).unwrap().lines() {
            let needle = needle.trim();
            if needle.is_empty() || needle.starts_with('#') {
                continue;
            }
            assert!(
                stdout.contains(needle),
                "{}: expected {needle:?} in\n{stdout}",
                case.display()
            );
        }
        assert_eq!(before, snapshot(&case), "{} changed", case.display());
        cases += 1;
    }
    assert!(cases >= 12, "only {cases} bad-input cases");
}
