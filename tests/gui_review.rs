//! Review mode driven through egui_kittest on a synthetic dataset on disk, with predictions
//! written by the real `stemmark predict`: the counts at any threshold and cut-off against the
//! library, Table I against `stemmark eval`, walking to a false negative, and accepting a
//! prediction as an annotation that lands on disk.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::path::{Path, PathBuf};

use assert_cmd::Command as Cmd;
use egui_kittest::Harness;
use stemmark::annotate::FrameKey;
use stemmark::dataset::{Dataset, FrameAnnotation, load_predictions};
use stemmark::evaluation::{FrameInput, evaluate};
use stemmark::gui::review::SourceChoice;
use stemmark::gui::{Command, Source, Workbench};
use support::gui::wait;

/// One sequence, A-W4, of `frames` generated 480×320 frames, predicted by `stemmark predict`.
fn predicted_dataset(dir: &Path, frames: usize) -> (PathBuf, PathBuf) {
    support::gui::predicted_dataset(dir, "kittest-review", frames, false)
}

fn harness(app: Workbench) -> Harness<'static, Workbench> {
    support::gui::harness(app, 1600.0, 1100.0)
}

/// Opens the dataset, then the predictions folder through the review panel's typed path.
fn open_with_predictions(root: &Path, pred: &Path) -> Harness<'static, Workbench> {
    let mut h = harness(Workbench::new(Source::Path(root.to_owned())).unwrap());
    wait(&mut h, "the dataset and its frame", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    h.state_mut().set_review_folder(&pred.display().to_string());
    h.state_mut().queue(Command::OpenPredictions);
    wait(&mut h, "the predictions folder", |a| {
        !a.is_reading_predictions() && !a.review_folders().is_empty()
    });
    wait(&mut h, "the review", |a| a.review_outcomes().is_some());
    h
}

/// The frames of A-W4 as the library's evaluation takes them, read from disk independently of
/// the GUI, with the detections scored `min_score` or higher.
fn frames_from_disk(root: &Path, pred: &Path, min_score: f64) -> Vec<FrameInput> {
    let dataset = Dataset::open(root).unwrap();
    let seq = dataset.sequence("A-W4").unwrap();
    seq.frames
        .iter()
        .map(|frame| {
            let ann: FrameAnnotation = dataset.load_annotation(seq, frame).unwrap();
            let mut seps =
                load_predictions(&pred.join("A-W4").join(format!("{}.json", frame.name)))
                    .unwrap()
                    .seps;
            seps.retain(|s| s.score >= min_score);
            FrameInput::from_annotation(&ann, seps)
        })
        .collect()
}

#[test]
fn counts_follow_the_sliders_and_agree_with_the_library_and_stemmark_eval() {
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 3);
    let mut h = open_with_predictions(&root, &pred);
    assert!(h.state().review_open());
    assert_eq!(h.state().sequence_review().unwrap().frames.len(), 3);

    for (t, cut) in [(40.0, 0.0), (12.0, 0.2), (5.0, 0.05), (80.0, 0.5)] {
        h.state_mut().set_review_cut(t, cut);
        h.step();
        let expected = evaluate(&frames_from_disk(&root, &pred, cut), t).unwrap();
        let got = &h.state().review_outcomes().unwrap().evaluation;
        assert_eq!(
            (got.tp, got.fp, got.fn_count, got.ignored),
            (
                expected.tp,
                expected.fp,
                expected.fn_count,
                expected.ignored
            ),
            "distance {t} px, cut-off {cut}"
        );
        let per_frame: usize = (0..3)
            .map(|f| h.state().review_counts(f).unwrap().errors())
            .sum();
        assert_eq!(per_frame, expected.fp + expected.fn_count);
    }

    let report_dir = dir.path().join("report");
    Cmd::cargo_bin("stemmark")
        .unwrap()
        .arg("eval")
        .arg(&root)
        .arg(&pred)
        .arg("--out")
        .arg(&report_dir)
        .assert()
        .success();
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report_dir.join("report.json")).unwrap()).unwrap();
    let rows = h.state().review_table().unwrap().unwrap();
    let sequence = rows.iter().find(|r| r.sequence == "A-W4").unwrap();
    let eval_row = &report["sequences"][0];
    assert_eq!(eval_row["sequence"], "A-W4");
    assert_eq!(sequence.ap, eval_row["table"]["ap"].as_f64().unwrap());
    assert_eq!(sequence.n_gt as u64, eval_row["n_gt"].as_u64().unwrap());
    let overall = rows.iter().find(|r| r.sequence == "overall").unwrap();
    assert_eq!(
        overall.ap,
        report["overall"]["table"]["ap"].as_f64().unwrap()
    );
    assert!(
        sequence.ap > 0.5,
        "the built-in model finds plants: AP {}",
        sequence.ap
    );
}

#[test]
fn the_error_walk_goes_to_a_false_negative_zoomed_on_it() {
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 2);
    let mut h = open_with_predictions(&root, &pred);
    // Above every score: nothing is kept, every annotated SEP is a false negative.
    h.state_mut().set_review_cut(40.0, 2.0);
    h.step();
    let errors = h.state().review_errors();
    assert!(!errors.is_empty());
    assert!(errors.iter().all(|e| e.score.is_none()));
    let last = *errors.last().unwrap();
    h.state_mut().queue(Command::PreviousError);
    h.step();
    h.step();
    let key = h.state().current_key().unwrap();
    let dataset = Dataset::open(&root).unwrap();
    let frame_name = &dataset.sequence("A-W4").unwrap().frames[last.frame].name;
    assert_eq!(key, FrameKey::new("A-W4", frame_name));
    let view = h.state().canvas_view();
    assert!(!view.fit && view.zoom >= 2.0);
    assert!((f64::from(view.center_in_image.x) - last.at.x).abs() < 1e-3);
    assert!((f64::from(view.center_in_image.y) - last.at.y).abs() < 1e-3);
}

#[test]
fn an_accepted_prediction_is_an_annotation_on_disk_and_undo_takes_it_back() {
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 1);
    // Remove the annotated plant that the best prediction found, so that the prediction is
    // unexplained: a missed annotation to accept.
    let dataset = Dataset::open(&root).unwrap();
    let seq = dataset.sequence("A-W4").unwrap();
    let frame = &seq.frames[0];
    let mut ann = dataset.load_annotation(seq, frame).unwrap();
    let seps = load_predictions(&pred.join("A-W4").join(format!("{}.json", frame.name)))
        .unwrap()
        .seps;
    let best = seps
        .iter()
        .max_by(|a, b| a.score.total_cmp(&b.score))
        .copied()
        .unwrap();
    let nearest = ann
        .plants
        .iter()
        .enumerate()
        .min_by(|(_, a), (_, b)| {
            let d = |p: &stemmark::dataset::Plant| {
                let s = p.sep_point();
                (s.x - best.x).powi(2) + (s.y - best.y).powi(2)
            };
            d(a).total_cmp(&d(b))
        })
        .map(|(i, _)| i)
        .unwrap();
    ann.plants.remove(nearest);
    let before = ann.plants.len();
    dataset.save_annotation(seq, frame, &ann).unwrap();

    let mut h = open_with_predictions(&root, &pred);
    assert_eq!(h.state().review_folders().len(), 1);
    h.state_mut().set_review_source(SourceChoice::Folder(0));
    h.state_mut().set_review_cut(5.0, best.score);
    h.step();
    h.state_mut().queue(Command::AcceptPredictionsOnFrame);
    h.step();
    wait(&mut h, "the save", Workbench::all_saved);
    let on_disk = Dataset::open(&root)
        .unwrap()
        .load_annotation(seq, frame)
        .unwrap();
    assert_eq!(on_disk.plants.len(), before + 1);
    let added = on_disk.plants.last().unwrap().sep_point();
    assert!((added.x - best.x).abs() < 1e-9 && (added.y - best.y).abs() < 1e-9);

    h.state_mut().queue(Command::Undo);
    h.step();
    wait(&mut h, "the save", Workbench::all_saved);
    let on_disk = Dataset::open(&root)
        .unwrap()
        .load_annotation(seq, frame)
        .unwrap();
    assert_eq!(on_disk.plants.len(), before);
}

#[test]
fn the_gallery_has_a_crop_per_error_and_a_click_opens_a_false_negative_zoomed() {
    use egui_kittest::kittest::Queryable;
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 2);
    let mut h = open_with_predictions(&root, &pred);
    h.state_mut().set_review_cut(12.0, 0.3);
    h.state_mut().queue(Command::ToggleGallery);
    h.step();
    wait(&mut h, "the crops", |a| {
        let (open, _, complete) = a.gallery_state();
        open && complete
    });
    let errors = h.state().review_errors();
    let (_, crops, _) = h.state().gallery_state();
    let distinct: std::collections::HashSet<(usize, i64, i64)> = errors
        .iter()
        .map(|e| (e.frame, e.at.x.round() as i64, e.at.y.round() as i64))
        .collect();
    assert_eq!(crops, distinct.len());
    let (index, fnr) = errors
        .iter()
        .enumerate()
        .find(|(_, e)| e.score.is_none())
        .map(|(i, e)| (i, *e))
        .expect("a false negative at cut-off 0.3");
    // The gallery lists the false positives first.
    assert!(errors[..index].iter().all(|e| e.score.is_some()));
    h.get_by_label(&stemmark::gui::review::gallery_label(&fnr))
        .click();
    h.step();
    h.step();
    assert_eq!(h.state().walked_error(), Some(index));
    let dataset = Dataset::open(&root).unwrap();
    let name = &dataset.sequence("A-W4").unwrap().frames[fnr.frame].name;
    assert_eq!(
        h.state().current_key().unwrap(),
        FrameKey::new("A-W4", name)
    );
    let view = h.state().canvas_view();
    assert!((f64::from(view.center_in_image.x) - fnr.at.x).abs() < 1e-3);
}
