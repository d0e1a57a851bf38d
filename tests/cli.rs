//! The real binary, end to end: synth → validate → gt → detect → eval, refusals, and the
//! bad-input corpus through `stemmark validate`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use ndarray::Array2;
use ndarray_npy::ReadNpyExt;
use predicates::prelude::*;
use stemmark::dataset::{
    Dataset, FrameAnnotation, FrameStatus, ImageSize, Plant, save_annotation_file,
};
use stemmark::geometry::Point;

mod support;
use support::snapshot;

fn stemmark() -> Command {
    Command::cargo_bin("stemmark").unwrap()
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
        "new",
        "add-sequence",
        "convert",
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
    // A cut-off that is not a number is refused before anything is written.
    stemmark()
        .arg("eval")
        .arg(&data)
        .arg(&pred)
        .args(["--cut-off", "NaN", "--out"])
        .arg(tmp.path().join("r4"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains(
            "--cut-off: the score cut-off NaN is not a finite",
        ));
    assert!(!tmp.path().join("r4").exists());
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
fn output_into_a_closed_pipe_is_not_a_panic() {
    // `stemmark validate … | head`: the reader is gone before the first line is written.
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/nan_coordinates");
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_stemmark"))
        .arg("validate")
        .arg(&case)
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(
        output.status.code(),
        Some(1),
        "the problems still decide the exit code"
    );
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

/// A synthetic dataset of `sequences`, one frame each, made by the real binary.
fn synth(out: &Path, sequences: &str) {
    stemmark()
        .args([
            "-q",
            "synth",
            "--frames",
            "1",
            "--seed",
            "3",
            "--sequences",
            sequences,
            "--out",
        ])
        .arg(out)
        .assert()
        .success();
}

/// `src` without its annotation files: the same frames, nothing annotated.
fn copy_without_annotations(src: &Path, dst: &Path) {
    for (path, bytes) in snapshot(src) {
        let rel = path.strip_prefix(src).unwrap();
        if rel.components().any(|c| c.as_os_str() == "annotations") {
            continue;
        }
        let out = dst.join(rel);
        std::fs::create_dir_all(out.parent().unwrap()).unwrap();
        std::fs::write(out, bytes).unwrap();
    }
}

fn all_plants(root: &Path) -> Vec<(String, String, Vec<Plant>)> {
    let ds = Dataset::open(root).unwrap();
    let mut out = Vec::new();
    for seq in &ds.sequences {
        for frame in &seq.frames {
            let ann = ds.load_annotation(seq, frame).unwrap();
            out.push((seq.id().to_owned(), frame.name.clone(), ann.plants));
        }
    }
    out
}

#[test]
fn convert_exports_and_imports_each_format_and_refuses_overwriting() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    synth(&data, "A-W4,B-W5");
    // Whatever the generator drew: an uncertain grass weed with a polygon and a note too.
    let ds = Dataset::open(&data).unwrap();
    let (seq, frame) = (&ds.sequences[0], &ds.sequences[0].frames[0]);
    let mut ann = ds.load_annotation(seq, frame).unwrap();
    let mut grass = Plant::point(ann.next_plant_id(), "grass_weed", Point::new(0.0, 0.0));
    grass.polygon = Some(vec![
        [100.5, 200.25],
        [140.0, 205.0],
        [131.75, 240.5],
        [98.0, 236.0],
    ]);
    grass.uncertain = true;
    grass.note = Some("half under a leaf".to_owned());
    ann.plants.push(grass);
    save_annotation_file(&frame.annotation, &ann, Some(&ds.meta), Some(ann.image)).unwrap();
    let original = all_plants(&data);
    let plants: usize = original.iter().map(|(_, _, p)| p.len()).sum();
    assert!(plants >= 4, "{original:?}");
    assert!(
        original
            .iter()
            .flat_map(|(_, _, p)| p)
            .any(|p| p.polygon.is_some())
    );
    for (format, files) in [("labelme", 2), ("coco", 2), ("cvat", 2)] {
        let out = tmp.path().join(format!("{format}-out"));
        stemmark()
            .arg("convert")
            .arg(&data)
            .args(["--to", format, "--out"])
            .arg(&out)
            .assert()
            .success()
            .stdout(predicate::str::contains(format!("wrote {files} file(s)")));
        let target = tmp.path().join(format!("{format}-dst"));
        copy_without_annotations(&data, &target);
        stemmark()
            .arg("convert")
            .arg(&out)
            .args(["--from", format, "--into"])
            .arg(&target)
            .assert()
            .success()
            .stdout(predicate::str::contains(format!(
                "imported {plants} plants in 2 frames"
            )));
        let back = all_plants(&target);
        assert_eq!(back.len(), original.len());
        for ((seq, frame, a), (_, _, b)) in original.iter().zip(&back) {
            assert_eq!(a.len(), b.len(), "{format} {seq} {frame}");
            for (p, q) in a.iter().zip(b) {
                assert_eq!((p.id, &p.class, p.uncertain), (q.id, &q.class, q.uncertain));
                assert!(
                    p.sep_point().distance(q.sep_point()) < 1e-9,
                    "{format}: {p:?} {q:?}"
                );
                assert_eq!(p.polygon, q.polygon, "{format}");
            }
        }
        // Again: refused without --overwrite, and nothing changes; with it, the same content.
        let before = snapshot(&target);
        stemmark()
            .arg("convert")
            .arg(&out)
            .args(["--from", format, "--into"])
            .arg(&target)
            .assert()
            .code(2)
            .stderr(predicate::str::contains("already have annotations"));
        assert_eq!(before, snapshot(&target));
        stemmark()
            .arg("convert")
            .arg(&out)
            .args(["--from", format, "--overwrite", "--into"])
            .arg(&target)
            .assert()
            .success();
        assert_eq!(all_plants(&target), back);
        // An export into a folder that is not empty is refused and leaves it alone.
        let before = snapshot(&out);
        stemmark()
            .arg("convert")
            .arg(&data)
            .args(["--to", format, "--out"])
            .arg(&out)
            .assert()
            .code(2)
            .stderr(predicate::str::contains("not empty"));
        assert_eq!(before, snapshot(&out));
    }
    // Neither direction given, or both: a usage error.
    stemmark()
        .arg("convert")
        .arg(&data)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--to FORMAT --out DIR"));
    stemmark()
        .arg("convert")
        .arg(&data)
        .args([
            "--to", "coco", "--from", "cvat", "--out", "x", "--into", "y",
        ])
        .assert()
        .code(2);
}

#[test]
fn convert_refuses_every_bad_import_without_writing() {
    let tmp = tempfile::tempdir().unwrap();
    let target = tmp.path().join("dst");
    support::blank_dataset(&target, "bad imports", &["0001", "0002"], 64, 48);
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/export");
    let before = snapshot(&target);
    let mut cases = 0;
    for entry in std::fs::read_dir(&corpus).unwrap() {
        let case = entry.unwrap().path();
        if !case.is_dir() {
            continue;
        }
        let name = case.file_name().unwrap().to_string_lossy().into_owned();
        let format = name.split('_').next().unwrap().to_owned();
        let output = stemmark()
            .arg("convert")
            .arg(&case)
            .args(["--strict", "--from", &format, "--into"])
            .arg(&target)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{name}: {stderr}");
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        for line in std::fs::read_to_string(case.join("expect.txt"))
            .unwrap()
            .lines()
        {
            let line = line.trim();
            if !line.is_empty() && !line.starts_with('#') {
                assert!(stderr.contains(line), "{name}: {line:?} not in {stderr}");
            }
        }
        assert!(
            stderr.contains(&name),
            "{name}: the file is not named: {stderr}"
        );
        assert_eq!(before, snapshot(&target), "{name}: the dataset changed");
        cases += 1;
    }
    assert_eq!(cases, 22);
}

#[test]
fn convert_lists_what_each_bad_import_left_out_and_says_so_in_its_exit_code() {
    let tmp = tempfile::tempdir().unwrap();
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/export");
    let mut cases = 0;
    for entry in std::fs::read_dir(&corpus).unwrap() {
        let case = entry.unwrap().path();
        if !case.is_dir() {
            continue;
        }
        let name = case.file_name().unwrap().to_string_lossy().into_owned();
        let target = tmp.path().join(&name);
        support::blank_dataset(&target, "bad imports", &["0001", "0002"], 64, 48);
        let before = snapshot(&target);
        let format = name.split('_').next().unwrap().to_owned();
        let output = stemmark()
            .arg("convert")
            .arg(&case)
            .args(["--from", &format, "--into"])
            .arg(&target)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        let code = output.status.code();
        assert!(matches!(code, Some(1 | 2)), "{name}: {code:?} {stderr}");
        let listed: Vec<&str> = stderr
            .lines()
            .filter(|l| l.starts_with("left out: "))
            .collect();
        assert!(!listed.is_empty(), "{name}: nothing listed: {stderr}");
        for line in std::fs::read_to_string(case.join("expect.txt"))
            .unwrap()
            .lines()
        {
            let line = line.trim();
            if !line.is_empty() && !line.starts_with('#') {
                assert!(
                    listed.iter().any(|l| l.contains(line) && l.contains(&name)),
                    "{name}: {line:?} not in a line naming the file: {stderr}"
                );
            }
        }
        if code == Some(2) {
            assert!(stderr.contains("nothing imported"), "{name}: {stderr}");
            assert_eq!(before, snapshot(&target), "{name}: the dataset changed");
        }
        // A frame gets nothing from an import that brought nothing into it: no frame is saved
        // without plants because all of its shapes were left out.
        for (path, bytes) in snapshot(&target) {
            if before.contains_key(&path) || path.extension().is_none_or(|e| e != "json") {
                continue;
            }
            let json: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            let empty = json
                .get("plants")
                .and_then(|p| p.as_array())
                .is_some_and(Vec::is_empty);
            // LabelMe has a file per frame: an empty frame must come from a file without shapes.
            let source = case.join("A-W4").join(path.file_name().unwrap());
            if empty && format == "labelme" && source.is_file() {
                let labelme: serde_json::Value =
                    serde_json::from_slice(&std::fs::read(&source).unwrap()).unwrap();
                let shapes = labelme["shapes"].as_array().map_or(0, Vec::len);
                assert_eq!(shapes, 0, "{name}: {} saved without plants", path.display());
            }
        }
        cases += 1;
    }
    assert_eq!(cases, 22);
}

#[test]
fn demo_runs_every_step_and_reuses_its_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    stemmark()
        .args(["demo", "--frames", "1", "--out"])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("no problems"))
        .stdout(predicate::str::contains("evaluated 5 frames"));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report/report.json")).unwrap()).unwrap();
    // Detections from the ground truth itself: every plant found.
    let table = &report["overall"]["table"];
    assert_eq!(table["ap"].as_f64(), Some(1.0), "{table}");
    let sequences = ["A-W4", "B-W5", "C-W6", "D-W8", "E-W5"];
    for seq in sequences {
        assert!(
            out.join("gt").join(seq).join("000000.npy").is_file(),
            "{seq}"
        );
        assert!(
            out.join("pred").join(seq).join("000000.json").is_file(),
            "{seq}"
        );
    }
    stemmark()
        .arg("validate")
        .arg(out.join("dataset"))
        .assert()
        .success();
    // A second run uses the dataset it made, without rewriting it.
    let dataset = snapshot(&out.join("dataset"));
    stemmark()
        .args(["demo", "--frames", "1", "--out"])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("using the demo dataset"));
    assert_eq!(dataset, snapshot(&out.join("dataset")));
}

/// The dataset of the `gt` test: one sequence of 40×30 frames; `0001` done with a certain plant
/// at (10.25, 7.75) and an uncertain one at (30.5, 20.5), `0002` in progress with one plant.
fn gt_dataset(root: &Path) {
    let ds = support::blank_dataset(root, "gt options", &["0001", "0002"], 40, 30);
    let seq = &ds.sequences[0];
    let size = ImageSize {
        width: 40,
        height: 30,
    };
    let mut done = FrameAnnotation::new(size);
    done.status = FrameStatus::Done;
    let mut uncertain = Plant::point(1, "sugar_beet", Point::new(30.5, 20.5));
    uncertain.uncertain = true;
    done.plants = vec![
        uncertain,
        Plant::point(2, "sugar_beet", Point::new(10.25, 7.75)),
    ];
    let mut open = FrameAnnotation::new(size);
    open.status = FrameStatus::InProgress;
    open.plants = vec![Plant::point(1, "dicot_weed", Point::new(20.0, 15.0))];
    for (frame, ann) in seq.frames.iter().zip([done, open]) {
        save_annotation_file(&frame.annotation, &ann, Some(&ds.meta), Some(size)).unwrap();
    }
}

fn read_map(path: &Path) -> Array2<f32> {
    Array2::<f32>::read_npy(std::fs::File::open(path).unwrap()).unwrap()
}

/// The largest difference between `map` and the formula over `seps` (in map pixels).
fn worst_against_formula(map: &Array2<f32>, seps: &[Point], sigma: f64) -> f64 {
    map.indexed_iter()
        .map(|((i, j), &v)| {
            let c = Point::new(j as f64 + 0.5, i as f64 + 0.5);
            let exact = seps
                .iter()
                .map(|p| (-c.distance_squared(*p) / (2.0 * sigma * sigma)).exp())
                .fold(0.0, f64::max);
            (f64::from(v) - exact).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn gt_options_and_uncertain_plants_left_out() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    gt_dataset(&data);
    let meta = Dataset::open(&data).unwrap().meta;

    // Defaults: the dataset's sigma and downsampling, done frames only.
    let gt = tmp.path().join("gt");
    stemmark()
        .arg("gt")
        .arg(&data)
        .arg("--out")
        .arg(&gt)
        .assert()
        .success()
        .stdout(predicate::str::contains("skipped 1 frames not done"));
    let k = meta.network_downsample;
    let map = read_map(&gt.join("A-W4/0001.npy"));
    assert_eq!(map.dim(), (30 / k as usize, 40 / k as usize));
    assert!(!gt.join("A-W4/0002.npy").exists());
    assert!(!gt.join("A-W4/0001.png").exists());
    let marker: serde_json::Value =
        serde_json::from_slice(&std::fs::read(gt.join("gt.json")).unwrap()).unwrap();
    assert_eq!(marker["sigma_px"].as_f64(), Some(meta.default_sigma_px));
    assert_eq!(marker["downsample"].as_u64(), Some(u64::from(k)));

    // Given options, the sequence named the folder way.
    let gt = tmp.path().join("gt2");
    stemmark()
        .arg("gt")
        .arg(&data)
        .args([
            "--sigma",
            "2.5",
            "--downsample",
            "1",
            "--sequence",
            "A_W4",
            "--preview",
            "--out",
        ])
        .arg(&gt)
        .assert()
        .success();
    let map = read_map(&gt.join("A-W4/0001.npy"));
    assert_eq!(map.dim(), (30, 40));
    assert!(gt.join("A-W4/0001.png").is_file());
    let certain = [Point::new(10.25, 7.75)];
    let worst = worst_against_formula(&map, &certain, 2.5);
    assert!(worst <= 1e-6, "max error {worst:e}");
    // Near the uncertain plant (30.5, 20.5) the map is empty: it shapes nothing.
    for (row, col) in [(20, 30), (19, 30), (20, 29), (21, 31)] {
        assert!(
            map[[row, col]] < 1e-7,
            "({row}, {col}): {}",
            map[[row, col]]
        );
    }
    assert!(map[[7, 10]] > 0.9);

    // At half resolution the SEP is mapped to p / 2 and sigma is in map pixels.
    let gt = tmp.path().join("gt3");
    stemmark()
        .arg("gt")
        .arg(&data)
        .args([
            "--sigma",
            "1.5",
            "--downsample",
            "2",
            "--all-frames",
            "--out",
        ])
        .arg(&gt)
        .assert()
        .success();
    let map = read_map(&gt.join("A-W4/0001.npy"));
    assert_eq!(map.dim(), (15, 20));
    let worst = worst_against_formula(&map, &[Point::new(5.125, 3.875)], 1.5);
    assert!(worst <= 1e-6, "max error {worst:e}");
    assert!(map[[10, 15]] < 1e-7);
    // --all-frames renders the frame in progress too.
    let open = read_map(&gt.join("A-W4/0002.npy"));
    let worst = worst_against_formula(&open, &[Point::new(10.0, 7.5)], 1.5);
    assert!(worst <= 1e-6, "max error {worst:e}");

    // Refusals: nothing written.
    for (args, message) in [
        (&["--sigma", "0"][..], "--sigma must be a positive number"),
        (&["--sigma", "nan"][..], "--sigma must be a positive number"),
        (
            &["--downsample", "0"][..],
            "--downsample must be at least 1",
        ),
        (&["--sequence", "Z-W9"][..], "Z-W9"),
    ] {
        let out = tmp.path().join("refused");
        stemmark()
            .arg("gt")
            .arg(&data)
            .args(args)
            .arg("--out")
            .arg(&out)
            .assert()
            .code(2)
            .stderr(predicate::str::contains(message));
        assert!(!out.exists(), "{args:?}");
    }
    // Only unfinished frames: a hint at --all-frames.
    let open_only = tmp.path().join("open-only");
    support::blank_dataset(&open_only, "open", &["0001"], 40, 30);
    let out = tmp.path().join("refused");
    stemmark()
        .arg("gt")
        .arg(&open_only)
        .arg("--out")
        .arg(&out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("--all-frames"));
    assert!(!out.exists());
}

/// Every file under `dir`, by path relative to it.
fn relative_tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    snapshot(dir)
        .into_iter()
        .map(|(p, b)| (p.strip_prefix(dir).unwrap().to_owned(), b))
        .collect()
}

fn export_cmd(data: &Path, out: &Path) -> Command {
    let mut cmd = stemmark();
    cmd.arg("export")
        .arg(data)
        .args([
            "--from-splits",
            "--rotations",
            "2",
            "--mirrors",
            "1",
            "--crops",
            "2",
            "--crop-size",
            "32",
            "--include-unfinished",
            "--out",
        ])
        .arg(out);
    cmd
}

#[test]
fn export_from_splits_refuses_bad_splits_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    synth(&data, "A-W4,B-W5,C-W6");
    let out = tmp.path().join("out");

    // No splits file yet.
    export_cmd(&data, &out)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("splits.json"));
    assert!(!out.exists());
    let splits = data.join("splits.json");
    for (text, message) in [
        (r#"{"train": "A-W4"}"#, "splits.json"),
        (r#"{"train": ["A-W4", "Z-W9"], "test": ["B-W5"]}"#, "Z-W9"),
        (
            r#"{"train": ["A-W4"], "test": ["A_W4"]}"#,
            "sequence-disjoint",
        ),
        (r#"{"train": ["A-W4"], "test": []}"#, "test split is empty"),
    ] {
        std::fs::write(&splits, text).unwrap();
        export_cmd(&data, &out)
            .assert()
            .code(2)
            .stderr(predicate::str::contains(message));
        assert!(!out.exists(), "{text}");
    }
    // --from-splits with sequences named on the command line: a usage error.
    export_cmd(&data, &out)
        .args(["--train", "A-W4"])
        .assert()
        .code(2);

    std::fs::write(&splits, r#"{"train": ["A_W4", "C-W6"], "test": ["B-W5"]}"#).unwrap();
    let reference = tmp.path().join("reference");
    export_cmd(&data, &reference)
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "train: A-W4, C-W6 (2 frames, 8 samples",
        ))
        .stdout(predicate::str::contains("test: B-W5 (1 frames, 4 samples"))
        .stdout(predicate::str::contains(
            "wrote 12 samples (0 already there)",
        ));
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(reference.join("manifest.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 12);
    for line in &lines {
        let expected = if line["sequence"] == "B-W5" {
            "test"
        } else {
            "train"
        };
        assert_eq!(line["split"], expected, "{line}");
    }

    // An interrupted run, as one leaves it: the last samples missing from the manifest (and one
    // of their files written), a torn last line, a sample whose file did not reach the disk.
    std::fs::create_dir_all(&out).unwrap();
    for (rel, bytes) in relative_tree(&reference) {
        let path = out.join(&rel);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
    let text = std::fs::read_to_string(out.join("manifest.jsonl")).unwrap();
    let kept: Vec<&str> = text.lines().take(9).collect();
    let mut torn = kept.join("\n");
    torn.push_str("\n{\"id\": \"C-W6_000000_r1");
    std::fs::write(out.join("manifest.jsonl"), torn).unwrap();
    for line in &lines[10..] {
        for file in line["files"].as_object().unwrap().values() {
            std::fs::remove_file(out.join(file.as_str().unwrap())).unwrap();
        }
    }
    std::fs::write(out.join(lines[0]["files"]["gt"].as_str().unwrap()), b"").unwrap();
    let mut description: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("export.json")).unwrap()).unwrap();
    description["complete"] = false.into();
    std::fs::write(out.join("export.json"), description.to_string()).unwrap();

    export_cmd(&data, &out)
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "wrote 4 samples (8 already there)",
        ));
    assert_eq!(relative_tree(&out), relative_tree(&reference));
    // Complete: a rerun writes nothing; other parameters into it are refused.
    export_cmd(&data, &out)
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "wrote 0 samples (12 already there)",
        ));
    export_cmd(&data, &out)
        .args(["--seed", "9"])
        .assert()
        .code(2)
        .stderr(predicate::str::contains("other parameters"));
    assert_eq!(relative_tree(&out), relative_tree(&reference));
    // A foreign folder is refused and left alone.
    let foreign = tmp.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("thesis.tex"), "precious").unwrap();
    export_cmd(&data, &foreign)
        .assert()
        .code(2)
        .stderr(predicate::str::contains("thesis.tex"));
    assert_eq!(relative_tree(&foreign).len(), 1);
}

/// `gt` killed in the middle leaves its folder unfinished (no gt.json yet): running it again into
/// the same folder redoes it instead of refusing the folder; the same for `detect` and `eval`
/// (which mark their folders the same way).
#[cfg(unix)]
#[test]
fn a_killed_gt_run_is_redone_into_its_own_folder() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let names: Vec<String> = (0..40).map(|i| format!("{i:04}")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    support::blank_dataset(&data, "killed gt", &names, 1296, 966);
    let out = dir.path().join("gt");
    let bin = env!("CARGO_BIN_EXE_stemmark");
    let mut child = std::process::Command::new(bin)
        .arg("gt")
        .arg(&data)
        .args(["--all-frames", "--preview", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Killed as soon as it has started writing (or, on a fast machine, after it finished).
    let mark = out.join(".stemmark-gt-unfinished");
    while !mark.exists() && child.try_wait().unwrap().is_none() {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    child.kill().unwrap(); // SIGKILL
    let _ = child.wait().unwrap();
    let killed_midway = !out.join("gt.json").exists();
    println!("killed before gt.json was written: {killed_midway}");
    // What a write in flight leaves when killed: the rerun removes it.
    let leftover = out.join("A-W4").join(".stemmark-0007.npy.tmp");
    if mark.exists() {
        std::fs::create_dir_all(leftover.parent().unwrap()).unwrap();
        std::fs::write(&leftover, b"half a map").unwrap();
    }

    stemmark()
        .arg("gt")
        .arg(&data)
        .args(["--all-frames", "--preview", "--out"])
        .arg(&out)
        .assert()
        .success();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("gt.json")).unwrap()).unwrap();
    assert_eq!(manifest["frames"], 40);
    assert!(!mark.exists(), "the finished run removes its mark");
    assert!(
        !leftover.exists(),
        "the rerun removes the killed run's temporary files"
    );
    for name in &names {
        let map = read_map(&out.join(format!("A-W4/{name}.npy")));
        assert_eq!(map.dim(), (483, 648));
    }

    // detect and eval leave the same mark while they write, and remove it when done.
    let pred = dir.path().join("pred");
    stemmark()
        .arg("detect")
        .arg(&out)
        .arg("--out")
        .arg(&pred)
        .assert()
        .success();
    assert!(!pred.join(".stemmark-detect-unfinished").exists());
    // A folder some other program filled is still refused.
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    stemmark()
        .arg("gt")
        .arg(&data)
        .args(["--all-frames", "--out"])
        .arg(&other)
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "not an earlier `stemmark gt` output",
        ));
}

/// An export whose estimate is far above the free space is refused before it writes anything,
/// with the figures.
#[test]
fn export_refuses_to_start_above_the_free_space() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    gt_dataset(&data);
    let out = dir.path().join("splits");
    // 16,384 samples of 8192² float32 inputs: petabytes, more than any disk has free.
    let assert = stemmark()
        .arg("export")
        .arg(&data)
        .args(["--train", "A-W4", "--crops", "1024", "--crop-size", "8192"])
        .args(["--dtype", "float32", "--out"])
        .arg(&out)
        .assert()
        .failure();
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    assert!(stderr.contains("16384 samples"), "{stderr}");
    assert!(stderr.contains("MB are free on the disk"), "{stderr}");
    assert!(stderr.contains("--force"), "{stderr}");
    assert!(
        !out.exists() || std::fs::read_dir(&out).unwrap().next().is_none(),
        "the refused export wrote"
    );
}

/// A sequence id that is not a plain name (`../../x`, an absolute path) would name output folders
/// outside `--out`: every command that writes refuses the dataset, naming its sequence.json, and
/// nothing is written anywhere (the whole temporary tree, outside folders included, is compared).
#[test]
fn a_sequence_id_that_leaves_the_output_folder_is_refused_everywhere() {
    let tmp = tempfile::tempdir().unwrap();
    let outside = tmp.path().join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    std::fs::write(outside.join("keep.txt"), b"an existing file").unwrap();
    for (n, id) in ["../../outside/x", "/tmp/stemmark-escape-test"]
        .iter()
        .enumerate()
    {
        let data = tmp.path().join(format!("work{n}")).join("data");
        synth(&data, "A-W4");
        let meta = data.join("sequences/A-W4/sequence.json");
        let mut json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&meta).unwrap()).unwrap();
        json["id"] = serde_json::Value::String((*id).to_owned());
        std::fs::write(&meta, serde_json::to_vec_pretty(&json).unwrap()).unwrap();
        let out = data.parent().unwrap().join("out");
        let before = snapshot(tmp.path());
        let commands: [&[&str]; 4] = [
            &["predict"],
            &["gt"],
            &["export", "--train", "A-W4"],
            &["convert", "--to", "labelme"],
        ];
        for args in commands {
            let assert = stemmark()
                .arg(args[0])
                .arg(&data)
                .args(&args[1..])
                .arg("--out")
                .arg(&out)
                .assert()
                .code(2)
                .stderr(predicate::str::contains("sequence.json"))
                .stderr(predicate::str::contains("must be a plain name"));
            drop(assert);
            assert_eq!(
                before,
                snapshot(tmp.path()),
                "{args:?} with id {id:?} wrote"
            );
        }
        assert!(!Path::new("/tmp/stemmark-escape-test").exists());
    }
}

/// A predictions folder a killed run left (its unfinished mark still there) is refused by `eval`
/// and `landmarks`, naming the mark and the command that finishes it, instead of being scored as
/// if the missing frames had no plants.
#[test]
fn eval_and_landmarks_refuse_a_predictions_folder_marked_unfinished() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    synth(&data, "A-W4");
    let gt = tmp.path().join("gt");
    stemmark()
        .arg("gt")
        .arg(&data)
        .arg("--out")
        .arg(&gt)
        .assert()
        .success();
    let pred = tmp.path().join("pred");
    stemmark()
        .arg("detect")
        .arg(&gt)
        .arg("--out")
        .arg(&pred)
        .assert()
        .success();
    std::fs::write(pred.join(".stemmark-detect-unfinished"), b"").unwrap();
    stemmark()
        .arg("eval")
        .arg(&data)
        .arg(&pred)
        .arg("--out")
        .arg(tmp.path().join("report"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains(".stemmark-detect-unfinished"))
        .stderr(predicate::str::contains("run `stemmark detect` again"));
    assert!(!tmp.path().join("report").join("report.json").exists());
    stemmark()
        .arg("landmarks")
        .arg(&data)
        .args(["--sequence", "A-W4", "--pred"])
        .arg(&pred)
        .arg("--out")
        .arg(tmp.path().join("map"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("marked unfinished"));
}
