//! Every case of the bad-input corpus `tests/bad/<case>/` gives a clear problem and changes
//! nothing: `validate_dataset` reports a problem containing every line of the case's
//! `expect.txt`, no file's bytes change, and opening plus loading gives an `Err`, never a panic.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use stemmark::dataset::{
    Dataset, DatasetError, load_frame_image, load_predictions, validate_dataset,
};

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("bad")
}

fn cases() -> Vec<PathBuf> {
    let mut cases: Vec<PathBuf> = std::fs::read_dir(corpus())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("expect.txt").is_file())
        .collect();
    cases.sort();
    cases
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut pending = vec![dir.to_owned()];
    while let Some(folder) = pending.pop() {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else {
                let bytes = std::fs::read(&path).unwrap();
                files.insert(path, bytes);
            }
        }
    }
    files
}

fn expectations(case: &Path) -> Vec<String> {
    std::fs::read_to_string(case.join("expect.txt"))
        .unwrap()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_owned)
        .collect()
}

/// Opens the dataset and loads everything it has, returning every error met.
fn open_and_load_all(root: &Path) -> Vec<DatasetError> {
    let mut errors = Vec::new();
    match Dataset::open(root) {
        Err(error) => errors.push(error),
        Ok(dataset) => {
            for seq in &dataset.sequences {
                for frame in &seq.frames {
                    if let Err(error) = dataset.load_annotation(seq, frame) {
                        errors.push(error);
                    }
                    if let Err(error) = load_frame_image(frame) {
                        errors.push(error);
                    }
                }
            }
        }
    }
    for path in snapshot(&root.join("predictions"))
        .into_keys()
        .filter(|p| p.is_file())
    {
        if let Err(error) = load_predictions(&path) {
            errors.push(error);
        }
    }
    errors
}

fn slashes(text: &str) -> String {
    text.replace('\\', "/")
}

/// Checks one case; returns what went wrong (empty when the case passes).
fn check_case(root: &Path, expect: &[String]) -> Vec<String> {
    let mut failures = Vec::new();
    let name = root.display();
    let before = snapshot(root);
    let report = validate_dataset(root);
    let shown: Vec<String> = report
        .problems
        .iter()
        .map(|p| slashes(&p.to_string()))
        .collect();
    if !shown
        .iter()
        .any(|problem| expect.iter().all(|e| problem.contains(e.as_str())))
    {
        failures.push(format!(
            "{name}: no problem contains all of {expect:?}; problems: {shown:#?}"
        ));
    }

    let errors = open_and_load_all(root);
    // The load errors name the file too (the first expectation starts with its name).
    let file = expect[0].split(": ").next().unwrap_or(&expect[0]);
    if !errors
        .iter()
        .any(|e| slashes(&e.to_string()).contains(file))
    {
        failures.push(format!("{name}: no load error names {file}: {errors:#?}"));
    }
    if before != snapshot(root) {
        failures.push(format!("{name}: files changed"));
    }
    failures
}

#[test]
fn corpus_has_the_required_cases() {
    let names: Vec<String> = cases()
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for required in [
        "truncated_json",
        "wrong_schema_version",
        "nan_coordinates",
        "infinite_coordinates",
        "outside_image",
        "polygon_two_vertices",
        "self_intersecting_polygon",
        "duplicate_plant_ids",
        "rgb_nir_size_mismatch",
        "missing_nir",
        "truncated_png",
        "label_wrong_size",
    ] {
        assert!(
            names.iter().any(|n| n == required),
            "missing case {required}"
        );
    }
}

#[test]
fn every_case_reports_its_problem_and_changes_nothing() {
    let cases = cases();
    assert!(cases.len() >= 12);
    let failures: Vec<String> = cases
        .iter()
        .flat_map(|case| check_case(case, &expectations(case)))
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[cfg(unix)]
#[test]
fn non_utf8_file_name_is_reported() {
    use std::ffi::OsStr;
    use std::os::unix::ffi::OsStrExt;

    // Git cannot carry such a name portably: copy a good case and add one.
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("non_utf8_name");
    copy_tree(&corpus().join("outside_image"), &root);
    let annotation = root.join("sequences/A-W4/annotations/0001.json");
    std::fs::write(
        &annotation,
        r#"{"schema_version": 1, "image": {"width": 8, "height": 6}, "plants": []}"#,
    )
    .unwrap();
    std::fs::remove_file(root.join("expect.txt")).unwrap();
    let rgb = root.join("sequences/A-W4/rgb");
    let bad = rgb.join(OsStr::from_bytes(b"fr\xffme.png"));
    std::fs::copy(rgb.join("0001.png"), &bad).unwrap();
    let failures = check_case(
        &root,
        &[
            "rgb/fr\u{fffd}me.png".to_owned(),
            "not valid UTF-8".to_owned(),
        ],
    );
    assert!(failures.is_empty(), "{failures:#?}");

    // Everything else of the dataset is fine: that is the only problem.
    let report = validate_dataset(&root);
    assert_eq!(report.problems.len(), 1, "{report}");
    assert_eq!(report.problems[0].path, bad);
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_tree(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

#[test]
fn not_a_dataset_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let report = validate_dataset(dir.path());
    assert_eq!(report.layout, None);
    assert_eq!(report.problems.len(), 1);
    assert!(
        report.problems[0].message.contains("not a dataset"),
        "{report}"
    );
    let missing = dir.path().join("nothing-here");
    let error = Dataset::open(&missing).unwrap_err();
    assert!(
        error.to_string().contains("dataset folder is missing"),
        "{error}"
    );
    assert!(!validate_dataset(&missing).is_ok());
}

#[test]
fn a_good_dataset_has_no_problems() {
    // The corpus cases minus their one defect: a fixed copy of `outside_image` validates.
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("good");
    copy_tree(&corpus().join("outside_image"), &root);
    std::fs::write(
        root.join("sequences/A-W4/annotations/0001.json"),
        r#"{"schema_version": 1, "image": {"width": 8, "height": 6}, "status": "done",
            "plants": [{"id": 1, "class": "sugar_beet", "sep": [8.0, 6.0]},
                       {"id": 2, "class": "grass_weed", "sep": [0, 0],
                        "polygon": [[1, 1], [3, 1], [3, 3], [1, 3]]}]}"#,
    )
    .unwrap();
    let report = validate_dataset(&root);
    assert!(report.is_ok(), "{report}");
    assert_eq!((report.sequences, report.frames), (1, 1));
}
