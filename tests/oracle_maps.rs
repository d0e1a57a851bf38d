//! Holds the ground truth (DESIGN §4.2), Otsu's threshold and SEP extraction (§4.3) to the oracle
//! cases computed with numpy, scipy and scikit-image.
#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2};
use ndarray_npy::read_npy;
use serde_json::Value;
use stemmark::dataset::{FrameAnnotation, ImageSize, Plant};
use stemmark::detection::{extract_seps, otsu_threshold};
use stemmark::geometry::Point;
use stemmark::ground_truth::{render, render_downsampled};

const TOLERANCE: f64 = 1e-6;

fn oracle_dir(kind: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/oracle")
        .join(kind)
}

/// The case names of a folder: the stems of its files that end in `suffix`, sorted.
fn cases(kind: &str, suffix: &str) -> Vec<(String, PathBuf)> {
    let dir = oracle_dir(kind);
    let mut names: Vec<(String, PathBuf)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter_map(|path| {
            let name = path.file_name()?.to_str()?.strip_suffix(suffix)?.to_owned();
            Some((name, dir.clone()))
        })
        .collect();
    names.sort();
    names
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn points(value: &Value) -> Vec<Point> {
    let pairs: Vec<[f64; 2]> = serde_json::from_value(value.clone()).unwrap();
    pairs.into_iter().map(Point::from).collect()
}

/// The largest absolute difference between two maps of the same shape.
fn worst_error(map: &Array2<f32>, expected: &Array2<f32>) -> f64 {
    map.iter()
        .zip(expected.iter())
        .map(|(&a, &b)| (f64::from(a) - f64::from(b)).abs())
        .fold(0.0, f64::max)
}

/// A frame annotation with the case's certain and uncertain SEPs as plants, uncertain ones
/// first (so that a renderer taking any prefix of the plants would be caught).
fn annotation_of(
    width: usize,
    height: usize,
    certain: &[Point],
    uncertain: &[Point],
) -> FrameAnnotation {
    let mut ann = FrameAnnotation::new(ImageSize {
        width: width as u32,
        height: height as u32,
    });
    for (flag, seps) in [(true, uncertain), (false, certain)] {
        for &sep in seps {
            let mut plant = Plant::point(ann.next_plant_id(), "sugar_beet", sep);
            plant.uncertain = flag;
            ann.plants.push(plant);
        }
    }
    ann
}

#[test]
fn ground_truth_oracle_cases() {
    let all = cases("gt", ".json");
    assert!(all.len() >= 6, "{all:?}");
    let mut with_uncertain = 0;
    for (name, dir) in all {
        let case = read_json(&dir.join(format!("{name}.json")));
        let width = case["width"].as_u64().unwrap() as usize;
        let height = case["height"].as_u64().unwrap() as usize;
        let sigma = case["sigma"].as_f64().unwrap();
        let certain = points(&case["seps"]);
        let uncertain = points(&case["uncertain"]);
        let expected: Array2<f32> = read_npy(dir.join(format!("{name}.expected.npy"))).unwrap();
        // The frame's plants, uncertain ones included, through the selection every caller uses
        // (DESIGN §4.2: only SEPs that are not uncertain shape the map).
        let ann = annotation_of(width, height, &certain, &uncertain);
        let seps = ann.certain_seps();
        assert_eq!(seps.len(), certain.len(), "{name}");
        for (map, how) in [
            (render(width, height, &seps, sigma).unwrap(), "render"),
            (
                render_downsampled(width as u32, height as u32, &seps, sigma, 1).unwrap(),
                "render_downsampled",
            ),
        ] {
            assert_eq!(map.dim(), expected.dim(), "{name} {how}");
            let worst = worst_error(&map, &expected);
            assert!(worst <= TOLERANCE, "{name} {how}: max abs error {worst:e}");
        }
        if !uncertain.is_empty() {
            // The case can tell: a map that kept the uncertain SEPs differs from the oracle's.
            let all_seps: Vec<Point> = ann.plants.iter().map(Plant::sep_point).collect();
            let wrong = render(width, height, &all_seps, sigma).unwrap();
            let worst = worst_error(&wrong, &expected);
            assert!(
                worst > 0.1,
                "{name}: its uncertain SEPs barely change the map ({worst:e})"
            );
            with_uncertain += 1;
        }
    }
    assert!(
        with_uncertain >= 2,
        "only {with_uncertain} case(s) with uncertain SEPs"
    );
}

#[test]
fn otsu_oracle_cases() {
    let all = cases("otsu", ".expected.json");
    assert!(all.len() >= 4, "{all:?}");
    for (name, dir) in all {
        let values: Array1<f32> = read_npy(dir.join(format!("{name}.npy"))).unwrap();
        let expected = read_json(&dir.join(format!("{name}.expected.json")));
        assert_eq!(expected["nbins"].as_u64(), Some(256), "{name}");
        let expected = expected["threshold"].as_f64().unwrap();
        let t = otsu_threshold(values.as_slice().unwrap()).unwrap();
        assert!(
            (t - expected).abs() <= TOLERANCE,
            "{name}: {t} vs {expected}"
        );
    }
}

#[test]
fn detection_oracle_cases() {
    let all = cases("detect", ".expected.json");
    assert!(all.len() >= 7, "{all:?}");
    for (name, dir) in all {
        let map: Array2<f32> = read_npy(dir.join(format!("{name}.npy"))).unwrap();
        let expected = read_json(&dir.join(format!("{name}.expected.json")));
        let expected: Vec<[f64; 3]> = expected["seps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                [
                    s["x"].as_f64().unwrap(),
                    s["y"].as_f64().unwrap(),
                    s["score"].as_f64().unwrap(),
                ]
            })
            .collect();
        let found = extract_seps(map.view()).unwrap();
        assert_eq!(found.len(), expected.len(), "{name}: {found:?}");
        // As sets: every expected SEP matches exactly one detection, within the tolerance.
        let mut taken = vec![false; found.len()];
        for e in &expected {
            let hit = found.iter().enumerate().position(|(k, d)| {
                !taken[k]
                    && (d.position.x - e[0]).abs() <= TOLERANCE
                    && (d.position.y - e[1]).abs() <= TOLERANCE
                    && (d.score - e[2]).abs() <= TOLERANCE
            });
            let Some(k) = hit else {
                panic!("{name}: no detection matches {e:?} in {found:?}");
            };
            taken[k] = true;
        }
    }
}
