//! Landmark maps through the real binary: two runs of one synthetic field mapped from their
//! annotations recover the generator's pose noise; refusals and the bad-input corpus
//! `tests/bad/landmarks/`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

mod support;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use rand::SeedableRng;
use serde_json::Value;
use stemmark::landmarks::LandmarkMap;
use stemmark::landmarks::comparison_schema;
use stemmark::landmarks::io::map_schema;
use stemmark::synthetic::{PoseErrors, SynthConfig, generate_dataset, sample_pose_error};

fn stemmark() -> Command {
    Command::cargo_bin("stemmark").unwrap()
}

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/landmarks")
}

fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut pending = vec![dir.to_owned()];
    while let Some(d) = pending.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                pending.push(p);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// Field A at weeks 4, 5 and 8 (three runs), full-size frames.
fn three_runs(out: &Path, frames: usize) {
    let config = SynthConfig {
        seed: 2017,
        sequences: ["A-W4", "E-W5", "H-W8"].map(String::from).to_vec(),
        frames,
        fields: [("E-W5", "A"), ("H-W8", "A")]
            .map(|(s, f)| (s.to_owned(), f.to_owned()))
            .into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, out, &|_, _| {}).unwrap();
}

fn build(data: &Path, sequence: &str, out: &Path) -> LandmarkMap {
    build_with(data, sequence, out, &[])
}

/// The annotation map of `sequence`, with `extra` arguments to `stemmark landmarks`.
fn build_with(data: &Path, sequence: &str, out: &Path, extra: &[&str]) -> LandmarkMap {
    stemmark()
        .args([
            "landmarks",
            data.to_str().unwrap(),
            "--sequence",
            sequence,
            "--annotations",
        ])
        .args(extra)
        .arg("--out")
        .arg(out)
        .assert()
        .success();
    for file in ["map.json", "map.csv", "map.geojson"] {
        assert!(out.join(file).is_file(), "{file}");
    }
    serde_json::from_value(read_json(&out.join("map.json"))).unwrap()
}

fn compare(a: &Path, b: &Path, out: &Path) -> Value {
    stemmark()
        .arg("compare-maps")
        .arg(a)
        .arg(b)
        .arg("--out")
        .arg(out)
        .assert()
        .success();
    for file in [
        "report.json",
        "report.csv",
        "maps.png",
        "maps.svg",
        "error_cdf.png",
        "error_cdf.svg",
    ] {
        assert!(out.join(file).is_file(), "{file}");
    }
    let report = read_json(&out.join("report.json"));
    let errors: Vec<String> = comparison_validator()
        .iter_errors(&report)
        .map(|e| format!("{} at {}", e, e.instance_path()))
        .collect();
    assert!(
        errors.is_empty(),
        "report.json against its schema: {errors:?}"
    );
    report
}

fn true_landmarks(path: &Path) -> HashMap<u64, [f64; 2]> {
    let mut reader = csv::Reader::from_path(path).unwrap();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[0].parse().unwrap(),
                [r[2].parse().unwrap(), r[3].parse().unwrap()],
            )
        })
        .collect()
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

/// The generator's noise model: the distance between the means of `ka` and `kb` independent
/// pose errors, averaged over many draws (metres).
fn expected_distance(pairs: &[(usize, usize)]) -> f64 {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let draws = 400;
    let mut total = 0.0;
    for _ in 0..draws {
        for &(ka, kb) in pairs {
            let mut mean = |k: usize| {
                let (mut x, mut y) = (0.0, 0.0);
                for _ in 0..k {
                    let (dx, dy) = sample_pose_error(&mut rng);
                    x += dx;
                    y += dy;
                }
                (x / k as f64, y / k as f64)
            };
            let (a, b) = (mean(ka.max(1)), mean(kb.max(1)));
            total += (a.0 - b.0).hypot(a.1 - b.1);
        }
    }
    total / (draws * pairs.len()) as f64
}

#[test]
fn two_runs_of_one_field_recover_the_pose_noise() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    // 40 frames a run: about 290 SEPs and 50 matches per comparison. With 20 the mean match
    // distance of one seeded pair of runs strays by a third from the noise model (its sampling
    // spread, from the frames' independent errors, is that wide).
    three_runs(&data, 40);
    stemmark().arg("validate").arg(&data).assert().success();

    // Each SEP's own ground point against the plant's true position: the recorded pose's error
    // (plus a fraction of a millimetre of heading error), so its quantiles are the paper's.
    let mut residuals_mm = Vec::new();
    let mut maps = BTreeMap::new();
    for seq in ["A-W4", "E-W5", "H-W8"] {
        let map = build(&data, seq, &tmp.path().join(format!("map_{seq}")));
        assert_eq!(map.frames.used, 40);
        assert!(map.landmarks.len() > 15, "{}", map.landmarks.len());
        let truth = true_landmarks(&data.join("sequences").join(seq).join("landmarks_true.csv"));
        for l in &map.landmarks {
            assert!(l.frames_visible >= l.frames_seen && l.frames_seen >= 1);
            for s in l.sources.iter().filter(|s| !s.uncertain) {
                let t = truth[&s.plant_id.unwrap()];
                residuals_mm.push((s.x_m - t[0]).hypot(s.y_m - t[1]) * 1e3);
            }
        }
        maps.insert(seq, map);
    }
    residuals_mm.sort_by(f64::total_cmp);
    let (median, p95) = (quantile(&residuals_mm, 0.5), quantile(&residuals_mm, 0.95));
    println!(
        "per-SEP ground error over {} SEPs: median {median:.2} mm (paper 3.1), 95 % {p95:.2} mm (paper 7.9)",
        residuals_mm.len()
    );
    assert!(residuals_mm.len() > 200);
    assert!((2.5..3.8).contains(&median), "median {median}");
    assert!((6.3..9.8).contains(&p95), "p95 {p95}");

    // Map against map: the match distances are those the noise model predicts for landmarks
    // averaged over the frames that saw them, with no bias.
    for (b, label) in [("E-W5", "4 and 5 weeks"), ("H-W8", "4 and 8 weeks")] {
        let report = compare(
            &tmp.path().join("map_A-W4"),
            &tmp.path().join(format!("map_{b}")),
            &tmp.path().join(format!("cmp_{b}")),
        );
        let (a_map, b_map) = (&maps["A-W4"], &maps[b]);
        let seen =
            |m: &LandmarkMap, id: u64| m.landmarks.iter().find(|l| l.id == id).unwrap().frames_seen;
        let matches = report["matches"].as_array().unwrap();
        let pairs: Vec<(usize, usize)> = matches
            .iter()
            .map(|m| {
                (
                    seen(a_map, m["a_id"].as_u64().unwrap()),
                    seen(b_map, m["b_id"].as_u64().unwrap()),
                )
            })
            .collect();
        let expected_mm = expected_distance(&pairs) * 1e3;
        let e = &report["error_mm"];
        let mean = e["distance_mm"]["mean"].as_f64().unwrap();
        println!(
            "{label}: {} matches, recall {:.3}, precision {:.3}, mean distance {mean:.2} mm \
             (noise model {expected_mm:.2} mm), x {:.2} ± {:.2}, y {:.2} ± {:.2} mm",
            matches.len(),
            report["recall"],
            report["precision"],
            e["x_mm"]["mean"].as_f64().unwrap(),
            e["x_mm"]["std"].as_f64().unwrap(),
            e["y_mm"]["mean"].as_f64().unwrap(),
            e["y_mm"]["std"].as_f64().unwrap(),
        );
        assert!(matches.len() >= 15);
        assert!(
            (mean / expected_mm - 1.0).abs() < 0.35,
            "{mean} vs {expected_mm}"
        );
        for axis in ["x_mm", "y_mm"] {
            assert!(e[axis]["mean"].as_f64().unwrap().abs() < 2.0, "{axis} bias");
        }
        assert!(report["recall"].as_f64().unwrap() > 0.75);
        assert!(report["precision"].as_f64().unwrap() > 0.75);
    }

    // The generator's true landmarks as map A score a map's accuracy.
    let truth = compare(
        &data.join("sequences/A-W4/landmarks_true.csv"),
        &tmp.path().join("map_A-W4"),
        &tmp.path().join("cmp_truth"),
    );
    assert!(
        truth["recall"].as_f64().unwrap() > 0.9,
        "{}",
        truth["recall"]
    );
    assert!(truth["error_mm"]["distance_mm"]["mean"].as_f64().unwrap() < 4.0);

    // The gated merge (the default) against the paper's: one landmark a plant, so the runs
    // match one to one where the paper's radius leaves duplicates.
    for seq in ["A-W4", "E-W5"] {
        build_with(
            &data,
            seq,
            &tmp.path().join(format!("paper_{seq}")),
            &["--merge", "paper"],
        );
    }
    let paper = compare(
        &tmp.path().join("paper_A-W4"),
        &tmp.path().join("paper_E-W5"),
        &tmp.path().join("cmp_paper"),
    );
    let gated = compare(
        &tmp.path().join("map_A-W4"),
        &tmp.path().join("map_E-W5"),
        &tmp.path().join("cmp_gated"),
    );
    let figures = |r: &Value| {
        (
            r["recall"].as_f64().unwrap(),
            r["precision"].as_f64().unwrap(),
        )
    };
    let ((pr, pp), (gr, gp)) = (figures(&paper), figures(&gated));
    println!("A-W4 vs E-W5: paper recall {pr:.3} precision {pp:.3}, gated {gr:.3} {gp:.3}");
    assert!(gr >= 0.95 && gp >= 0.95, "gated {gr} {gp}");
    assert!(gr + gp > pr + pp, "gated {gr} {gp}, paper {pr} {pp}");
    let a_map = &maps["A-W4"];
    assert_eq!(a_map.merge.as_ref().unwrap().method.name(), "gated");
    for l in &a_map.landmarks {
        let mut frames: Vec<&str> = l.sources.iter().map(|s| &*s.frame).collect();
        frames.dedup();
        assert_eq!(
            frames.len(),
            l.sources.len(),
            "two SEPs of a frame in {}",
            l.id
        );
        assert!(l.observations >= 1 && l.covariance_m2.is_some());
    }
    // Weighted by observations, the report's errors are still the noise model's size.
    let weighted = gated["error_mm_weighted"]["distance_mm"]["mean"]
        .as_f64()
        .unwrap();
    assert!(weighted > 0.5 && weighted < 8.0, "{weighted}");

    // GeoJSON: one point feature per landmark, in metres.
    let geo = read_json(&tmp.path().join("map_A-W4/map.geojson"));
    assert_eq!(geo["type"], "FeatureCollection");
    assert_eq!(
        geo["features"].as_array().unwrap().len(),
        maps["A-W4"].landmarks.len()
    );
    assert_eq!(geo["features"][0]["geometry"]["type"], "Point");
}

/// `poses.csv` or `poses_true.csv` as (x, y) in metres, in frame order.
fn positions(path: &Path) -> Vec<(f64, f64)> {
    let mut reader = csv::Reader::from_path(path).unwrap();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (r[1].parse().unwrap(), r[2].parse().unwrap())
        })
        .collect()
}

#[test]
fn correlated_pose_errors_have_the_paper_s_quantiles_and_drift_slowly() {
    // 200 runs of 20 tiny frames (each run's errors start from the stationary distribution, so
    // many short runs sample it better than a few long ones): the recorded poses' errors
    // against the true ones.
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("small");
    let config = SynthConfig {
        seed: 9,
        sequences: (0..200).map(|k| format!("S{k}-W5")).collect(),
        frames: 20,
        width: 16,
        height: 16,
        fields: Default::default(),
        pose_errors: PoseErrors::Correlated,
        ..SynthConfig::default()
    };
    generate_dataset(&config, &data, &|_, _| {}).unwrap();
    let (mut lengths, mut steps) = (Vec::new(), Vec::new());
    let (mut lag0, mut lag1) = (0.0, 0.0);
    for seq in &config.sequences {
        let dir = data.join("sequences").join(seq);
        let recorded = positions(&dir.join("poses.csv"));
        let truth = positions(&dir.join("poses_true.csv"));
        let e: Vec<(f64, f64)> = recorded
            .iter()
            .zip(&truth)
            .map(|(r, t)| (r.0 - t.0, r.1 - t.1))
            .collect();
        lengths.extend(e.iter().map(|d| d.0.hypot(d.1) * 1e3));
        steps.extend(
            e.windows(2)
                .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) * 1e3),
        );
        lag0 += e.iter().map(|d| d.0 * d.0).sum::<f64>();
        lag1 += e.windows(2).map(|w| w[0].0 * w[1].0).sum::<f64>();
        let meta = read_json(&dir.join("sequence.json"));
        assert_eq!(meta["synthetic"]["pose_errors"], "correlated");
    }
    lengths.sort_by(f64::total_cmp);
    steps.sort_by(f64::total_cmp);
    let (median, p95) = (quantile(&lengths, 0.5), quantile(&lengths, 0.95));
    let step = quantile(&steps, 0.5);
    let rho = lag1 / lag0;
    println!(
        "correlated pose errors over {} frames: median {median:.2} mm (paper 3.1), 95 % \
         {p95:.2} mm (paper 7.9); consecutive frames differ by {step:.2} mm (median), lag-one \
         correlation of x {rho:.2}",
        lengths.len()
    );
    assert!((2.5..3.8).contains(&median), "median {median}");
    assert!((6.3..9.8).contains(&p95), "p95 {p95}");
    assert!(step < 1.5, "{step}");
    assert!(rho > 0.8, "{rho}");

    // Three full-size runs of one field through the binary: the poses carry their covariance,
    // and the gated merge reads it.
    let field = tmp.path().join("field");
    stemmark()
        .args([
            "synth",
            "--out",
            field.to_str().unwrap(),
            "--sequences",
            "A-W4,E-W5",
        ])
        .args([
            "--field",
            "E-W5=A",
            "--frames",
            "16",
            "--pose-errors",
            "correlated",
        ])
        .assert()
        .success();
    let header = std::fs::read_to_string(field.join("sequences/A-W4/poses.csv")).unwrap();
    assert!(
        header.starts_with("frame,x_m,y_m,yaw_rad,cov_xx_m2,cov_xy_m2,cov_yy_m2,cov_yaw_rad2\n")
    );
    let maps: Vec<LandmarkMap> = ["A-W4", "E-W5"]
        .iter()
        .map(|seq| build(&field, seq, &tmp.path().join(format!("map_{seq}"))))
        .collect();
    for map in &maps {
        let merge = map.merge.as_ref().unwrap();
        assert_eq!(merge.poses_with_covariance, 16);
    }
    let report = compare(
        &tmp.path().join("map_A-W4"),
        &tmp.path().join("map_E-W5"),
        &tmp.path().join("cmp"),
    );
    let (recall, precision) = (
        report["recall"].as_f64().unwrap(),
        report["precision"].as_f64().unwrap(),
    );
    println!("correlated poses, A-W4 vs E-W5: recall {recall:.3}, precision {precision:.3}");
    assert!(recall >= 0.9 && precision >= 0.9, "{recall} {precision}");
}

#[test]
fn maps_from_predictions_take_the_model_s_cut_off_unless_told() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames: 2,
        width: 480,
        height: 320,
        fields: Default::default(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &data, &|_, _| {}).unwrap();
    let pred = tmp.path().join("pred");
    stemmark()
        .arg("predict")
        .arg(&data)
        .arg("--out")
        .arg(&pred)
        .assert()
        .success();
    let marker = read_json(&pred.join("predict.json"));
    assert_eq!(marker["score_cut_off"], 0.479);
    assert_eq!(marker["score_cut_off_from"], "the built-in model's card");
    let map_with = |extra: &[&str], out: &str, says: &str| -> Value {
        let out = tmp.path().join(out);
        stemmark()
            .arg("landmarks")
            .arg(&data)
            .args(["--sequence", "A-W4", "--pred"])
            .arg(&pred)
            .args(extra)
            .arg("--out")
            .arg(&out)
            .assert()
            .success()
            .stdout(predicates::str::contains(says));
        read_json(&out.join("map.json"))
    };
    let map = map_with(
        &[],
        "m1",
        "minimum score 0.479: the model's cut-off, from the built-in model's card",
    );
    assert_eq!(map["min_score"], 0.479);
    assert_eq!(map["min_score_from"], "the built-in model's card");
    let map = map_with(
        &["--min-score", "0.2"],
        "m2",
        "minimum score 0.2 (--min-score)",
    );
    assert_eq!(map["min_score"], 0.2);
    assert_eq!(map["merge"]["method"], "gated");
    let map = map_with(
        &["--merge", "paper", "--min-score", "0.2"],
        "m3",
        "(--min-score)",
    );
    assert_eq!(map["merge"]["method"], "paper");
    assert!(map["merge"].get("gate_chi2").is_none());
    // A folder whose marker names no cut-off (a model without a card): every detection, said.
    let mut marker = marker;
    marker["score_cut_off"] = Value::Null;
    std::fs::write(pred.join("predict.json"), marker.to_string()).unwrap();
    let map = map_with(&[], "m4", "no minimum score");
    assert!(map["min_score"].is_null());
    // Settings out of range are refused by name.
    for (flag, value) in [
        ("--gate", "1.5"),
        ("--gate", "0"),
        ("--sep-sigma-mm", "0"),
        ("--pose-error-mm", "nan"),
    ] {
        stemmark()
            .arg("landmarks")
            .arg(&data)
            .args(["--sequence", "A-W4", "--annotations", flag, value, "--out"])
            .arg(tmp.path().join("refused"))
            .assert()
            .code(2)
            .stderr(predicates::str::contains(flag));
    }
}

fn schema_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("dataset_schema/v1")
        .join(name)
}

fn map_validator() -> jsonschema::Validator {
    jsonschema::draft202012::new(&read_json(&schema_path("map.schema.json"))).unwrap()
}

fn comparison_validator() -> jsonschema::Validator {
    jsonschema::draft202012::new(&read_json(&schema_path("map_comparison.schema.json"))).unwrap()
}

/// The committed schema `name` equals `generated` (`STEMMARK_REGENERATE=1` rewrites it) and is
/// a valid draft 2020-12 schema of format version 1.
fn check_committed_schema(name: &str, generated: &Value) -> Value {
    let mut generated = serde_json::to_string_pretty(generated).unwrap();
    generated.push('\n');
    let path = schema_path(name);
    if std::env::var_os("STEMMARK_REGENERATE").is_some_and(|v| v == "1") {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} differs from the types (run with STEMMARK_REGENERATE=1)",
        path.display()
    );
    let value: Value = serde_json::from_str(&committed).unwrap();
    jsonschema::meta::validate(&value).unwrap();
    assert_eq!(value["properties"]["schema_version"]["const"], 1);
    value
}

/// `dataset_schema/v1/map.schema.json` is generated from the map's types
/// (`STEMMARK_REGENERATE=1 cargo test --test landmarks committed` rewrites it).
#[test]
fn the_committed_map_schema_matches_the_types() {
    check_committed_schema("map.schema.json", &map_schema());
    // The corpus's empty map is a valid version 1 map.
    assert!(map_validator().is_valid(&read_json(&corpus().join("maps/empty.json"))));
}

/// `dataset_schema/v1/map_comparison.schema.json` is generated from the report's types; every
/// report `compare-maps` writes in these tests is checked against it.
#[test]
fn the_committed_comparison_schema_matches_the_types() {
    check_committed_schema("map_comparison.schema.json", &comparison_schema());
}

#[test]
fn frames_without_pose_are_skipped_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames: 3,
        width: 400,
        height: 300,
        fields: Default::default(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &data, &|_, _| {}).unwrap();
    let poses = data.join("sequences/A-W4/poses.csv");
    let text = std::fs::read_to_string(&poses).unwrap();
    let kept: Vec<&str> = text.lines().filter(|l| !l.starts_with("000001")).collect();
    std::fs::write(&poses, kept.join("\n") + "\n").unwrap();
    stemmark()
        .arg("validate")
        .arg(&data)
        .assert()
        .success()
        .stderr(predicates::str::contains("1 of 3 frames have no pose"));
    let out = tmp.path().join("map");
    stemmark()
        .args([
            "landmarks",
            data.to_str().unwrap(),
            "--sequence",
            "A_W4",
            "--annotations",
        ])
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(predicates::str::contains("1 frames without a pose"));
    let map = read_json(&out.join("map.json"));
    let errors: Vec<String> = map_validator()
        .iter_errors(&map)
        .map(|e| format!("{}: {e}", e.instance_path()))
        .collect();
    assert!(errors.is_empty(), "map.json against its schema: {errors:?}");
    assert_eq!(map["frames"]["without_pose"], 1);
    assert_eq!(map["frames"]["without_pose_names"][0], "000001");
    assert_eq!(map["schema_version"], 1);
}

#[test]
fn refusals() {
    let tmp = tempfile::tempdir().unwrap();
    // The plantcentroids layout has no poses.
    let pc = tmp.path().join("pc/A_W4");
    for dir in ["rgb_undistorted", "nir", "label_sparse"] {
        std::fs::create_dir_all(pc.join(dir)).unwrap();
    }
    image::RgbImage::new(8, 6)
        .save(pc.join("rgb_undistorted/0001.png"))
        .unwrap();
    image::GrayImage::new(8, 6)
        .save(pc.join("nir/0001.png"))
        .unwrap();
    image::GrayImage::new(8, 6)
        .save(pc.join("label_sparse/0001.png"))
        .unwrap();
    stemmark()
        .args([
            "landmarks",
            tmp.path().join("pc").to_str().unwrap(),
            "--sequence",
            "A-W4",
            "--annotations",
            "--out",
        ])
        .arg(tmp.path().join("m1"))
        .assert()
        .code(2)
        .stderr(predicates::str::contains(
            "plantcentroids layout has no camera poses",
        ));
    // A dataset without a camera block, and one without poses.
    let data = tmp.path().join("blank");
    support::blank_dataset(&data, "blank", &["f1"], 8, 6);
    stemmark()
        .args([
            "landmarks",
            data.to_str().unwrap(),
            "--sequence",
            "A-W4",
            "--annotations",
            "--out",
        ])
        .arg(tmp.path().join("m2"))
        .assert()
        .code(2)
        .stderr(predicates::str::contains("no camera block"));
    // Neither --pred nor --annotations.
    stemmark()
        .args([
            "landmarks",
            data.to_str().unwrap(),
            "--sequence",
            "A-W4",
            "--out",
            "x",
        ])
        .assert()
        .code(2);
}

/// A blank 8×6 dataset with frames f1 and f2, a camera, and `poses` as its poses.csv.
fn posed_dataset(root: &Path, poses: &Path) {
    support::blank_dataset(root, "posed", &["f1", "f2"], 8, 6);
    let meta_path = root.join("dataset.json");
    let mut meta = read_json(&meta_path);
    meta["camera"] = serde_json::json!({"height_m": 0.9, "fx_px": 3000.0, "fy_px": 3000.0, "cx_px": 4.0, "cy_px": 3.0});
    std::fs::write(&meta_path, serde_json::to_vec_pretty(&meta).unwrap()).unwrap();
    std::fs::copy(poses, root.join("sequences/A-W4/poses.csv")).unwrap();
}

#[test]
fn bad_pose_files_name_the_file_and_line() {
    let mut cases: Vec<PathBuf> = std::fs::read_dir(corpus().join("poses"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    cases.sort();
    assert!(cases.len() >= 6);
    for case in cases {
        let expect = std::fs::read_to_string(case.with_extension("expect")).unwrap();
        let expect = expect.trim();
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("d");
        posed_dataset(&root, &case);
        let before = snapshot(&root);
        let out = stemmark()
            .arg("validate")
            .arg(&root)
            .assert()
            .code(1)
            .get_output()
            .stdout
            .clone();
        let out = String::from_utf8(out).unwrap();
        assert!(
            out.contains("poses.csv: ") && out.contains(expect),
            "{}: {out}",
            case.display()
        );
        if !case.ends_with("unknown_frame.csv") {
            let err = stemmark()
                .args([
                    "landmarks",
                    root.to_str().unwrap(),
                    "--sequence",
                    "A-W4",
                    "--annotations",
                    "--out",
                ])
                .arg(tmp.path().join("map"))
                .assert()
                .code(2)
                .get_output()
                .stderr
                .clone();
            let err = String::from_utf8(err).unwrap();
            assert!(
                err.contains(expect) && err.contains("poses.csv"),
                "{}: {err}",
                case.display()
            );
            assert!(!tmp.path().join("map").exists());
        }
        assert_eq!(before, snapshot(&root), "{}", case.display());
    }
    // A camera of height 0 is refused by validation.
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("d");
    posed_dataset(&root, &corpus().join("poses/unknown_frame.csv"));
    let mut meta = read_json(&root.join("dataset.json"));
    meta["camera"]["height_m"] = serde_json::json!(0.0);
    std::fs::write(
        root.join("dataset.json"),
        serde_json::to_vec(&meta).unwrap(),
    )
    .unwrap();
    stemmark()
        .arg("validate")
        .arg(&root)
        .assert()
        .code(1)
        .stdout(predicates::str::contains("/camera/height_m"));
}

#[test]
fn bad_maps_are_refused_and_an_empty_map_gives_zeros() {
    let maps = corpus().join("maps");
    let empty = maps.join("empty.json");
    let tmp = tempfile::tempdir().unwrap();
    let before = snapshot(&maps);
    let mut cases: Vec<PathBuf> = std::fs::read_dir(&maps)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.with_extension("expect").is_file() && p.extension().is_some_and(|e| e != "expect")
        })
        .collect();
    cases.sort();
    assert!(cases.len() >= 6);
    for case in cases {
        let expect = std::fs::read_to_string(case.with_extension("expect")).unwrap();
        let out = tmp.path().join(case.file_name().unwrap());
        stemmark()
            .arg("compare-maps")
            .arg(&empty)
            .arg(&case)
            .arg("--out")
            .arg(&out)
            .assert()
            .code(2)
            .stderr(predicates::str::contains(expect.trim()))
            .stderr(predicates::str::contains(
                case.file_name().unwrap().to_str().unwrap(),
            ));
        assert!(!out.exists());
    }
    let out = tmp.path().join("zeros");
    let report = compare(&empty, &empty, &out);
    assert_eq!(report["precision"], 0.0);
    assert_eq!(report["recall"], 0.0);
    assert_eq!(report["error_mm"]["distance_mm"]["mean"], 0.0);
    assert_eq!(before, snapshot(&maps));
}
