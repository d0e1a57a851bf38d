//! The prediction cache in the workbench, driven through egui_kittest on a synthetic dataset on
//! disk: a model run keeps its predictions in the dataset, the dataset opened again reads them
//! instead of running the network (counted, not timed), review mode shows them, a frame whose
//! file changed and another model are predicted anew, and `stemmark eval` reads the cache's
//! folder as a predictions folder.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use assert_cmd::Command as Cmd;
use egui::Modifiers;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use stemmark::annotate::FrameKey;
use stemmark::gui::predict::{Prediction, PredictionCounts};
use stemmark::gui::{Source, Workbench};
use stemmark::synthetic::{SynthConfig, generate_dataset};
use support::gui::wait;

/// One sequence, A-W4, of `frames` generated 320×224 frames.
fn dataset(dir: &Path, frames: usize) -> PathBuf {
    let root = dir.join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames,
        width: 320,
        height: 224,
        fields: Default::default(),
        name: "kittest-cache".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &root, &|_, _| {}).unwrap();
    root
}

fn harness(app: Workbench) -> Harness<'static, Workbench> {
    support::gui::harness(app, 1400.0, 1000.0)
}

fn open(root: &Path) -> Harness<'static, Workbench> {
    let mut h = harness(Workbench::new(Source::Path(root.to_owned())).unwrap());
    wait(&mut h, "the dataset and its frame", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    h
}

fn press(h: &mut Harness<'_, Workbench>, modifiers: Modifiers, key: egui::Key) {
    h.key_press_modifiers(modifiers, key);
    h.step();
    h.step();
}

/// Runs the model on the sequence on screen (Shift+R) and waits for the run to end.
fn run_sequence(h: &mut Harness<'_, Workbench>) -> String {
    press(h, Modifiers::SHIFT, egui::Key::R);
    wait(h, "the sequence run", |a| {
        !a.is_model_busy() && a.model_run_outcome().is_some()
    });
    h.state().model_run_outcome().unwrap().to_owned()
}

fn keys(frames: usize) -> Vec<FrameKey> {
    (0..frames)
        .map(|i| FrameKey::new("A-W4", &format!("{i:06}")))
        .collect()
}

fn predictions(h: &Harness<'_, Workbench>, keys: &[FrameKey]) -> Vec<Prediction> {
    keys.iter()
        .map(|k| h.state().prediction_of(k).unwrap().clone())
        .collect()
}

/// The model folders of the dataset's cache.
fn cache_folders(root: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join(".stemmark").join("predictions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    dirs.sort();
    dirs
}

#[test]
fn reopening_reads_the_cache_and_a_changed_frame_or_model_is_predicted_again() {
    let dir = tempfile::tempdir().unwrap();
    let frames = 2;
    let root = dataset(dir.path(), frames);
    let keys = keys(frames);

    // First session: every frame inferred, and kept in the dataset.
    let mut h = open(&root);
    let outcome = run_sequence(&mut h);
    assert!(outcome.contains("2 predicted, 0 failed"), "{outcome}");
    assert!(!outcome.contains("cache"), "{outcome}");
    assert_eq!(
        h.state().prediction_counts(),
        PredictionCounts {
            inferred: 2,
            from_cache: 0
        }
    );
    let first = predictions(&h, &keys);
    drop(h);
    let folders = cache_folders(&root);
    assert_eq!(folders.len(), 1, "one model, one folder: {folders:?}");
    let cache = folders.first().unwrap().clone();
    for key in &keys {
        for ext in ["json", "npy"] {
            let file = cache.join("A-W4").join(format!("{}.{ext}", key.frame));
            assert!(file.is_file(), "{} is missing", file.display());
        }
    }

    // The cache is a predictions folder `stemmark eval` reads.
    let report = dir.path().join("report");
    Cmd::cargo_bin("stemmark")
        .unwrap()
        .arg("eval")
        .arg(&root)
        .arg(&cache)
        .arg("--out")
        .arg(&report)
        .assert()
        .success();
    // … and scores as `stemmark predict`'s folder of the same frames does: the same SEPs, so
    // the same AP and counts, table and curves alike.
    let cli = dir.path().join("cli-pred");
    Cmd::cargo_bin("stemmark")
        .unwrap()
        .arg("predict")
        .arg(&root)
        .arg("--out")
        .arg(&cli)
        .assert()
        .success();
    let cli_report = dir.path().join("cli-report");
    Cmd::cargo_bin("stemmark")
        .unwrap()
        .arg("eval")
        .arg(&root)
        .arg(&cli)
        .arg("--out")
        .arg(&cli_report)
        .assert()
        .success();
    let scores = |report: &Path| -> Vec<serde_json::Value> {
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(report.join("report.json")).unwrap()).unwrap();
        let seq = r["sequences"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["sequence"] == "A-W4")
            .unwrap()
            .clone();
        let mut out = vec![seq["n_detections"].clone(), seq["table"].clone()];
        out.extend(seq["curves"].as_array().unwrap().iter().cloned());
        out
    };
    let from_cache = scores(&report);
    assert!(
        from_cache[1]["tp"].as_u64().unwrap() > 0,
        "{:?}",
        from_cache[1]
    );
    assert_eq!(from_cache, scores(&cli_report));

    // Second session: nothing inferred, the same predictions, and review mode shows them.
    let mut h = open(&root);
    let outcome = run_sequence(&mut h);
    assert!(
        outcome.contains("2 predicted, 0 failed; 2 read from the cache"),
        "{outcome}"
    );
    assert_eq!(
        h.state().prediction_counts(),
        PredictionCounts {
            inferred: 0,
            from_cache: 2
        }
    );
    assert_eq!(
        predictions(&h, &keys),
        first,
        "bit for bit what was inferred"
    );
    let on_screen = h.state().current_key().unwrap();
    assert!(h.state().prediction_from_cache(&on_screen));
    assert!(h.query_by_label("Read from the cache").is_some());
    assert!(h.state().prediction_overlay_on_screen());
    press(&mut h, Modifiers::NONE, egui::Key::E);
    wait(&mut h, "the review", |a| a.review_outcomes().is_some());
    assert_eq!(h.state().sequence_review().unwrap().frames.len(), frames);
    assert!(h.state().review_outcomes().unwrap().evaluation.tp > 0);
    drop(h);

    // A frame whose NIR file was touched is inferred again; the other is read.
    let touched = keys.last().unwrap();
    let nir = root.join(format!("sequences/A-W4/nir/{}.png", touched.frame));
    let file = std::fs::File::options().write(true).open(&nir).unwrap();
    file.set_modified(SystemTime::now() - Duration::from_secs(60))
        .unwrap();
    drop(file);
    let mut h = open(&root);
    let outcome = run_sequence(&mut h);
    assert!(outcome.contains("1 read from the cache"), "{outcome}");
    assert_eq!(
        h.state().prediction_counts(),
        PredictionCounts {
            inferred: 1,
            from_cache: 1
        }
    );
    assert!(!h.state().prediction_from_cache(touched));

    // Another model: its own folder, inferred, never the built-in model's entries.
    let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/models/tiny_valid.onnx");
    h.state_mut().set_model_path(&tiny.display().to_string());
    press(&mut h, Modifiers::COMMAND, egui::Key::M);
    wait(&mut h, "the tiny model", |a| {
        !a.is_model_busy() && a.model().is_some_and(|m| !m.builtin)
    });
    press(&mut h, Modifiers::NONE, egui::Key::R);
    wait(&mut h, "the tiny model's prediction", |a| {
        !a.is_model_busy() && a.prediction_of_current_frame().is_some()
    });
    assert_eq!(
        h.state().prediction_counts(),
        PredictionCounts {
            inferred: 2,
            from_cache: 1
        }
    );
    assert!(!h.state().prediction_from_cache(&on_screen));
    assert_eq!(cache_folders(&root).len(), 2);
}
