//! The map view driven through egui_kittest: two maps written by the real `stemmark landmarks`
//! from two synthetic runs of one field, opened through the view's typed paths; the figures
//! against `stemmark compare-maps`' report.json and the library; the footprint of the frame on
//! screen; a click on a landmark in the plot opening the frame that saw it best, centred on its
//! SEP; maps built in the workbench from annotations and from predictions against the CLI's.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::path::Path;

use assert_cmd::Command as Cmd;
use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use serde_json::Value;
use stemmark::dataset::poses::read_poses;
use stemmark::dataset::{Dataset, Predictions, ScoredSep};
use stemmark::gui::maps::MapSlot;
use stemmark::gui::{Command, Source, Workbench};
use stemmark::landmarks::sequence::footprint_m;
use stemmark::landmarks::{LandmarkMap, compare_maps, read_map};
use stemmark::synthetic::{SynthConfig, generate_dataset};
use support::gui::wait;

const WIDTH: u32 = 480;
const HEIGHT: u32 = 320;

/// Field A at weeks 4 and 5 (two runs), `frames` small frames each.
fn two_runs(root: &Path, frames: usize) {
    let config = SynthConfig {
        seed: 2017,
        sequences: ["A-W4", "E-W5"].map(String::from).to_vec(),
        frames,
        width: WIDTH,
        height: HEIGHT,
        fields: [("E-W5".to_owned(), "A".to_owned())].into(),
        name: "kittest-maps".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, root, &|_, _| {}).unwrap();
}

fn stemmark() -> Cmd {
    Cmd::cargo_bin("stemmark").unwrap()
}

/// `stemmark landmarks` of `sequence`, from the annotations or from a predictions folder.
fn cli_map(root: &Path, sequence: &str, pred: Option<&Path>, out: &Path) -> LandmarkMap {
    let mut cmd = stemmark();
    cmd.arg("landmarks")
        .arg(root)
        .args(["--sequence", sequence]);
    match pred {
        Some(p) => cmd.arg("--pred").arg(p),
        None => cmd.arg("--annotations"),
    };
    cmd.arg("--out").arg(out).assert().success();
    read_map(&out.join("map.json")).unwrap()
}

fn harness(app: Workbench) -> Harness<'static, Workbench> {
    support::gui::harness(app, 1600.0, 1100.0)
}

/// Opens a Maps menu entry as a user would.
fn maps_menu(h: &mut Harness<'_, Workbench>, entry: &str) {
    h.get_by_label("Maps").click();
    for _ in 0..4 {
        h.step();
    }
    h.get_by_label_contains(entry).click();
    for _ in 0..4 {
        h.step();
    }
}

fn click_at(h: &mut Harness<'_, Workbench>, pos: Pos2) {
    h.event(Event::PointerMoved(pos));
    h.step();
    for pressed in [true, false] {
        h.event(Event::PointerButton {
            pos,
            button: PointerButton::Primary,
            pressed,
            modifiers: Modifiers::NONE,
        });
        h.step();
    }
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// Opens map `slot` through the view: the path typed into its field, then its Open button.
fn open_map(h: &mut Harness<'_, Workbench>, slot: MapSlot, path: &Path) {
    h.state_mut()
        .set_map_path(slot, &path.display().to_string());
    h.step();
    h.get_by_label(&format!("Open map {}…", slot.name()))
        .click();
    wait(h, "the map", |a| {
        !a.is_loading_map(slot) && a.map_in(slot).is_some()
    });
}

/// Frame on screen and the footprint the library gives for it from poses.csv.
fn expected_footprint(root: &Path, h: &Harness<'_, Workbench>) -> [[f64; 2]; 4] {
    let dataset = Dataset::open(root).unwrap();
    let key = h.state().current_key().unwrap();
    let seq = dataset.sequence(&key.sequence).unwrap();
    let poses = read_poses(&seq.dir.join("poses.csv")).unwrap();
    let pose = poses.get(&key.frame).unwrap();
    footprint_m(pose, dataset.meta.camera.as_ref().unwrap(), WIDTH, HEIGHT)
}

#[test]
fn two_maps_compared_in_the_view_agree_with_compare_maps_and_a_click_opens_the_best_frame() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    two_runs(&root, 14);
    let (map_a, map_b) = (dir.path().join("map-a"), dir.path().join("map-b"));
    let a = cli_map(&root, "A-W4", None, &map_a);
    let b = cli_map(&root, "E-W5", None, &map_b);
    assert!(a.landmarks.len() >= 3 && b.landmarks.len() >= 3, "{a:?}");
    let report_dir = dir.path().join("cmp");
    stemmark()
        .arg("compare-maps")
        .arg(&map_a)
        .arg(&map_b)
        .arg("--out")
        .arg(&report_dir)
        .assert()
        .success();
    let report = read_json(&report_dir.join("report.json"));

    let mut h = harness(Workbench::new(Source::Path(root.clone())).unwrap());
    wait(&mut h, "the dataset and its frame", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    maps_menu(&mut h, "Map view");
    assert!(h.state().maps_open());
    open_map(&mut h, MapSlot::A, &map_a.join("map.json"));
    open_map(&mut h, MapSlot::B, &map_b);
    wait(&mut h, "the comparison", |a| a.map_comparison().is_some());

    // The figures are compare-maps' report, to the last bit, and the panel shows them.
    let c = h.state().map_comparison().unwrap().unwrap().clone();
    assert_eq!(
        c.matches.len() as u64,
        report["counts"]["matches"].as_u64().unwrap()
    );
    assert_eq!(
        c.a.landmarks as u64,
        report["counts"]["a"]["landmarks"].as_u64().unwrap()
    );
    assert_eq!(
        c.b.landmarks as u64,
        report["counts"]["b"]["landmarks"].as_u64().unwrap()
    );
    assert_eq!(c.precision, f(&report["precision"]));
    assert_eq!(c.recall, f(&report["recall"]));
    let e = &report["error_mm"];
    assert_eq!(c.errors.x_mm.mean, f(&e["x_mm"]["mean"]));
    assert_eq!(c.errors.x_mm.std, f(&e["x_mm"]["std"]));
    assert_eq!(c.errors.y_mm.mean, f(&e["y_mm"]["mean"]));
    assert_eq!(c.errors.y_mm.std, f(&e["y_mm"]["std"]));
    assert_eq!(c.errors.distance_mm.mean, f(&e["distance_mm"]["mean"]));
    assert_eq!(
        c.outliers_a.len(),
        report["outliers_a"].as_array().unwrap().len()
    );
    assert_eq!(
        c.outliers_b.len(),
        report["outliers_b"].as_array().unwrap().len()
    );
    for text in [
        format!("{:.1} %", 100.0 * f(&report["precision"])),
        format!("{:.1} %", 100.0 * f(&report["recall"])),
        format!(
            "{:.2} ± {:.2} mm",
            f(&e["x_mm"]["mean"]),
            f(&e["x_mm"]["std"])
        ),
        format!(
            "{:.2} ± {:.2} mm",
            f(&e["y_mm"]["mean"]),
            f(&e["y_mm"]["std"])
        ),
        format!("{:.2} mm", f(&e["distance_mm"]["mean"])),
    ] {
        // Precision and recall may show the same figure (both 100.0 % with the gated merge).
        assert!(
            h.query_all_by_label(&text).next().is_some(),
            "the panel shows {text}"
        );
    }

    // Another match radius: the library's comparison at it.
    h.state_mut().set_match_radius_mm(3.0);
    wait(&mut h, "the comparison at 3 mm", |a| {
        a.map_comparison()
            .and_then(Result::ok)
            .is_some_and(|c| (c.match_radius_m - 0.003).abs() < 1e-12)
    });
    let expected = compare_maps(&a.landmarks, &b.landmarks, 0.003);
    let got = h.state().map_comparison().unwrap().unwrap();
    assert_eq!(got.matches.len(), expected.matches.len());
    assert_eq!(
        (got.precision, got.recall),
        (expected.precision, expected.recall)
    );
    h.state_mut().set_match_radius_mm(70.0);
    wait(&mut h, "the comparison at 70 mm", |a| {
        a.map_comparison().and_then(Result::ok).is_some_and(|c| {
            c.matches.len() == report["counts"]["matches"].as_u64().unwrap() as usize
        })
    });

    // The footprint of the frame on screen: its image corners through the georeferencing.
    wait(&mut h, "the footprint", |a| {
        a.current_footprint_m().is_some()
    });
    assert_eq!(
        h.state().current_footprint_m().unwrap(),
        expected_footprint(&root, &h)
    );
    assert!(
        h.query_by_label_contains("Frame on screen").is_some(),
        "legend entry"
    );

    // A click on the rightmost landmark of B opens the frame whose SEP of it is nearest to the
    // image centre, centred on that SEP.
    let landmark = b
        .landmarks
        .iter()
        .filter(|l| !l.sources.is_empty())
        .max_by(|p, q| p.x_m.total_cmp(&q.x_m))
        .unwrap();
    let best = landmark
        .sources
        .iter()
        .min_by(|p, q| {
            let d = |s: &stemmark::landmarks::map::SourceSep| {
                (s.u_px - f64::from(WIDTH) / 2.0).hypot(s.v_px - f64::from(HEIGHT) / 2.0)
            };
            d(p).total_cmp(&d(q)).then_with(|| p.frame.cmp(&q.frame))
        })
        .unwrap();
    let pos = h.state().landmark_in_ui(MapSlot::B, landmark.id).unwrap();
    click_at(&mut h, pos);
    h.step();
    h.step();
    // The SEP the click opened is on the canvas, not behind the map window.
    let sep = h
        .state()
        .ui_from_image(stemmark::geometry::Point::new(best.u_px, best.v_px))
        .unwrap();
    let window = h.state().maps_window_rect().unwrap();
    assert!(h.state().canvas_rect().unwrap().contains(sep));
    assert!(
        !window.contains(sep),
        "SEP at {sep:?} under the map window {window:?}"
    );
    let key = h.state().current_key().unwrap();
    assert_eq!(
        (key.sequence.as_str(), key.frame.as_str()),
        ("E-W5", &*best.frame)
    );
    // Zoomed on the SEP; centred on it unless the window covers the centre, when the canvas
    // pans it into the part the window leaves free (checked above).
    let view = h.state().canvas_view();
    assert!(!view.fit && view.zoom >= 2.0);
    let highlight = h.state().map_highlight().unwrap();
    assert_eq!(
        (highlight.slot, highlight.landmark_id),
        (MapSlot::B, landmark.id)
    );
    assert!(
        h.query_by_label(&format!("Landmark {} of map B", landmark.id))
            .is_some()
    );
    // The footprint follows the frame on screen (the poses of E-W5 read in their turn).
    wait(&mut h, "the footprint of the new frame", |a| {
        a.current_footprint_m().is_some()
    });
    assert_eq!(
        h.state().current_footprint_m().unwrap(),
        expected_footprint(&root, &h)
    );

    // "Build map of this sequence" maps E-W5 from the annotations in memory into A: the map
    // `stemmark landmarks --annotations` wrote.
    maps_menu(&mut h, "Build map of this sequence");
    wait(&mut h, "the built map", |a| {
        !a.is_loading_map(MapSlot::A) && a.map_in(MapSlot::A).is_some_and(|m| m.sequence == "E-W5")
    });
    assert_eq!(h.state().map_in(MapSlot::A).unwrap().landmarks, b.landmarks);
    wait(&mut h, "the comparison of a map with itself", |a| {
        a.map_comparison()
            .and_then(Result::ok)
            .is_some_and(|c| c.a.landmarks == b.landmarks.len())
    });
    let c = h.state().map_comparison().unwrap().unwrap();
    assert_eq!(c.matches.len(), c.a.landmarks - c.a.uncertain);
    assert_eq!(c.errors.distance_mm.mean, 0.0);
}

/// Predictions of E-W5 written by hand (the annotated SEPs, scored 0.5, and one weak detection a
/// frame), opened in review mode: the map built from them in the view is the CLI's.
#[test]
fn a_map_built_from_the_review_s_predictions_is_the_one_stemmark_landmarks_writes() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    two_runs(&root, 3);
    let dataset = Dataset::open(&root).unwrap();
    let seq = dataset.sequence("E-W5").unwrap();
    let pred = dir.path().join("pred");
    for frame in &seq.frames {
        let ann = dataset.load_annotation(seq, frame).unwrap();
        let mut seps: Vec<ScoredSep> = ann
            .plants
            .iter()
            .map(|p| ScoredSep {
                x: p.sep[0],
                y: p.sep[1],
                score: 0.5,
            })
            .collect();
        seps.push(ScoredSep {
            x: 20.0,
            y: 30.0,
            score: 0.05,
        });
        let predictions = Predictions {
            schema_version: 1,
            sequence: "E-W5".into(),
            frame: frame.name.clone(),
            downsample: 2.0,
            source: None,
            seps,
            extra: Default::default(),
        };
        stemmark::predictions::write_predictions(&pred, &predictions).unwrap();
    }
    // The marker `stemmark predict` writes, naming the model's cut-off: both leave out the
    // 0.05 detections by it.
    std::fs::write(
        pred.join("predict.json"),
        serde_json::json!({
            "kind": "stemmark-predict",
            "complete": true,
            "model": "m.onnx",
            "score_cut_off": 0.3,
            "score_cut_off_from": "card.json of m.onnx",
        })
        .to_string(),
    )
    .unwrap();
    let cli = cli_map(&root, "E-W5", Some(&pred), &dir.path().join("map-pred"));
    assert_eq!(cli.min_score, Some(0.3));
    assert!(cli.landmarks.iter().all(|l| l.mean_score == Some(0.5)));

    let mut h = harness(Workbench::new(Source::Path(root.clone())).unwrap());
    wait(&mut h, "the dataset and its frame", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    h.state_mut().set_review_folder(&pred.display().to_string());
    h.state_mut().queue(Command::OpenPredictions);
    wait(&mut h, "the predictions folder", |a| {
        !a.is_reading_predictions() && !a.review_folders().is_empty()
    });
    let e_w5 = h
        .state()
        .document()
        .unwrap()
        .dataset
        .sequences
        .iter()
        .position(|s| s.id() == "E-W5")
        .unwrap();
    h.state_mut().queue(Command::ToggleMaps);
    h.step();
    go_to_sequence(&mut h, e_w5);
    h.state_mut().queue(Command::BuildMapFromPredictions);
    wait(&mut h, "the map from predictions", |a| {
        !a.is_loading_map(MapSlot::B) && a.map_in(MapSlot::B).is_some()
    });
    let built = h.state().map_in(MapSlot::B).unwrap();
    assert_eq!(built.source.kind, "predictions");
    assert_eq!(built.landmarks, cli.landmarks);
    assert_eq!(built.frames.used, cli.frames.used);
    assert_eq!(built.min_score, Some(0.3));
    assert_eq!(built.min_score_from.as_deref(), Some("card.json of m.onnx"));
}

/// Shows the first frame of sequence `seq` (as the browser does).
fn go_to_sequence(h: &mut Harness<'_, Workbench>, seq: usize) {
    while h.state().current_key().unwrap().sequence
        != h.state().document().unwrap().dataset.sequences[seq].id()
    {
        h.state_mut().queue(Command::NextFrame);
        h.step();
    }
    h.step();
}
