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
use egui_kittest::kittest::Queryable;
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

/// `report.json` of the real `stemmark eval` of `pred` against the dataset, written into `out`.
fn eval_report(root: &Path, pred: &Path, out: &Path) -> serde_json::Value {
    Cmd::cargo_bin("stemmark")
        .unwrap()
        .arg("eval")
        .arg(root)
        .arg(pred)
        .arg("--out")
        .arg(out)
        .assert()
        .success();
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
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

    let report = eval_report(&root, &pred, &dir.path().join("report"));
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
    // The score slider on screen does not round the cut-off away from the prediction's score.
    assert_eq!(h.state().review_cut(), (5.0, best.score));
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
    // A cut-off at the upper quartile of the scores: the plants only the other three quarters
    // found become false negatives.
    let mut scores: Vec<f64> = frames_from_disk(&root, &pred, 0.0)
        .iter()
        .flat_map(|f| f.detections.iter().map(|d| d.score))
        .collect();
    scores.sort_by(f64::total_cmp);
    let cut = scores[scores.len() * 3 / 4];
    h.state_mut().set_review_cut(12.0, cut);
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
        .unwrap_or_else(|| panic!("a false negative at cut-off {cut}"));
    // The gallery lists the false positives first.
    assert!(errors[..index].iter().all(|e| e.score.is_some()));
    // On a laptop's screen, where the gallery covers the middle of the canvas.
    h.set_size(egui::vec2(1280.0, 720.0));
    h.step();
    h.get_by_label(&stemmark::gui::review::gallery_label(&fnr))
        .scroll_to_me();
    h.step();
    h.get_by_label(&stemmark::gui::review::gallery_label(&fnr))
        .click();
    h.step();
    h.step();
    h.step();
    assert_eq!(h.state().walked_error(), Some(index));
    let dataset = Dataset::open(&root).unwrap();
    let name = &dataset.sequence("A-W4").unwrap().frames[fnr.frame].name;
    assert_eq!(
        h.state().current_key().unwrap(),
        FrameKey::new("A-W4", name)
    );
    // The gallery stepped aside: the false negative is on the canvas, not behind the window.
    let at = h.state().ui_from_image(fnr.at).unwrap();
    let window = h.state().gallery_window_rect().unwrap();
    assert!(h.state().canvas_rect().unwrap().contains(at));
    assert!(
        !window.expand(-1.0).contains(at),
        "{at:?} under the gallery {window:?}"
    );
}

/// A second predictions set made from the first on disk: each frame loses its best prediction
/// and gains a confident one in the corner farthest from its annotations.
fn altered_copy(root: &Path, pred: &Path, out: &Path) {
    let dataset = Dataset::open(root).unwrap();
    let seq = dataset.sequence("A-W4").unwrap();
    std::fs::create_dir_all(out.join("A-W4")).unwrap();
    for frame in &seq.frames {
        let file = pred.join("A-W4").join(format!("{}.json", frame.name));
        let mut json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
        let ann = dataset.load_annotation(seq, frame).unwrap();
        let corners = [(2.0, 2.0), (478.0, 2.0), (2.0, 318.0), (478.0, 318.0)];
        let nearest = |(x, y): (f64, f64)| {
            ann.plants
                .iter()
                .map(|p| {
                    let s = p.sep_point();
                    (s.x - x).hypot(s.y - y)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let far = corners
            .into_iter()
            .max_by(|a, b| nearest(*a).total_cmp(&nearest(*b)))
            .unwrap();
        assert!(nearest(far) > 80.0, "a corner far from every plant");
        let seps = json["seps"].as_array_mut().unwrap();
        let best = (0..seps.len())
            .max_by(|&a, &b| {
                seps[a]["score"]
                    .as_f64()
                    .unwrap()
                    .total_cmp(&seps[b]["score"].as_f64().unwrap())
            })
            .unwrap();
        seps.remove(best);
        seps.push(serde_json::json!({"x": far.0, "y": far.1, "score": 0.97}));
        std::fs::write(
            out.join("A-W4").join(format!("{}.json", frame.name)),
            serde_json::to_vec_pretty(&json).unwrap(),
        )
        .unwrap();
    }
}

/// Opens `pred_b` as a second folder through the panel's typed path, and reviews the first.
fn open_second_folder(h: &mut Harness<'static, Workbench>, pred_b: &Path) {
    h.state_mut()
        .set_review_folder(&pred_b.display().to_string());
    h.state_mut().queue(Command::OpenPredictions);
    wait(h, "the second folder", |a| {
        !a.is_reading_predictions() && a.review_folders().len() == 2
    });
    h.state_mut().set_review_source(SourceChoice::Folder(0));
}

#[test]
fn two_predictions_sets_compared_curve_table_and_the_errors_only_one_makes() {
    use egui_kittest::kittest::Queryable;
    use stemmark::evaluation::{Review, disagreement, frame_errors};
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 3);
    let pred_b = dir.path().join("pred-b");
    altered_copy(&root, &pred, &pred_b);
    let mut h = open_with_predictions(&root, &pred);
    open_second_folder(&mut h, &pred_b);
    let (t, cut) = (12.0, 0.1);
    h.state_mut().set_review_cut(t, cut);
    h.step();

    // Choose B through the panel, as a user does: the "Compare with" drop-down, then the folder.
    h.get_by_label("Compare with").click();
    h.run();
    h.get_by_label("Folder: pred-b").click();
    h.step();
    h.step();
    let c = h.state().comparison().expect("a comparison");
    assert_eq!(c.source, SourceChoice::Folder(1));

    // B's counts and its per-frame differences from A, against the library on the files.
    // Every prediction read (the cut-off applied by the review, as the panel does).
    let frames_a = frames_from_disk(&root, &pred, f64::NEG_INFINITY);
    let frames_b = frames_from_disk(&root, &pred_b, f64::NEG_INFINITY);
    let (ea, eb) = (
        Review::new(frames_a.clone()).unwrap().at(t, cut).unwrap(),
        Review::new(frames_b.clone()).unwrap().at(t, cut).unwrap(),
    );
    let kept = evaluate(&frames_from_disk(&root, &pred_b, cut), t).unwrap();
    assert_eq!(
        (eb.tp, eb.fp, eb.fn_count),
        (kept.tp, kept.fp, kept.fn_count)
    );
    let out_b = &c.outcomes.as_ref().unwrap().evaluation;
    assert_eq!(
        (out_b.tp, out_b.fp, out_b.fn_count),
        (eb.tp, eb.fp, eb.fn_count)
    );
    let (fa, fb) = (frame_errors(&ea, &frames_a), frame_errors(&eb, &frames_b));
    assert_eq!(c.frames.len(), 3);
    let mut planted = 0;
    for f in 0..3 {
        let expected = disagreement(&fa[f], &fb[f], t);
        assert_eq!(c.frames[&f], expected, "frame {f}");
        // The planted corner prediction is B's mistake alone.
        let last = frames_b[f].detections.len() - 1;
        planted += usize::from(expected.false_only_in_b.contains(&last));
    }
    assert_eq!(planted, 3);
    let ((a_fn, a_fp), (b_fn, b_fp)) = c.totals();
    assert!(b_fp >= 3 && a_fn + a_fp + b_fn + b_fp > 0);

    // Both rows of Table I: B's agrees with stemmark eval on B's folder.
    let report = eval_report(&root, &pred_b, &dir.path().join("report-b"));
    let b_rows = c.table().unwrap().unwrap();
    let b_row = b_rows.iter().find(|r| r.sequence == "A-W4").unwrap();
    assert_eq!(
        b_row.ap,
        report["sequences"][0]["table"]["ap"].as_f64().unwrap()
    );
    let a_row_ap = h
        .state()
        .review_table()
        .unwrap()
        .unwrap()
        .iter()
        .find(|r| r.sequence == "A-W4")
        .unwrap()
        .ap;
    assert!(
        a_row_ap > b_row.ap,
        "B lost its best predictions: A {a_row_ap}, B {}",
        b_row.ap
    );

    // B's curve at the chosen distance, drawn beside A's, is the library's.
    let b_curve = c
        .outcomes
        .as_ref()
        .unwrap()
        .curves
        .iter()
        .find(|curve| curve.threshold_px == t)
        .unwrap();
    let whole_b = evaluate(&frames_b, t).unwrap();
    assert_eq!(b_curve.evaluation.ap, whole_b.ap);

    // A click on a frame of "Frames where A and B differ" opens it.
    let (worst, _) = c.frames_by_disagreement()[0];
    let dataset = Dataset::open(&root).unwrap();
    let name = dataset.sequence("A-W4").unwrap().frames[worst].name.clone();
    let row = format!("{} {name} · only A", worst + 1);
    h.get_by_label_contains(&row).scroll_to_me();
    h.step();
    h.step();
    h.get_by_label_contains(&row).click();
    h.step();
    h.step();
    assert_eq!(
        h.state().current_key().unwrap(),
        FrameKey::new("A-W4", &name)
    );

    // Nothing chosen: no comparison.
    h.state_mut().set_review_compare(None);
    h.step();
    assert!(h.state().comparison().is_none());
}

/// A predictions folder written by hand, scored by hand (DESIGN §4.4) rather than by the
/// library the panel calls: two frames, four certain SEPs and one uncertain, seven detections.
/// Ranked: 0.9 TP, 0.8 TP, 0.7 FP, 0.65 ignored (the uncertain SEP), 0.6 TP, 0.5 FP (its SEP
/// taken), 0.3 FP. AP = 0.5 × 1 + 0.25 × 0.75 = 0.6875; MAD (2 + 5 + 5) / 3 = 4 px. The score
/// slider is dragged with the pointer to between 0.5 and 0.6, which leaves out the last two.
#[test]
fn a_hand_written_predictions_folder_gives_the_hand_computed_counts_and_ap() {
    use stemmark::dataset::{FrameStatus, Predictions, ScoredSep, save_predictions};
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let config = stemmark::synthetic::SynthConfig {
        sequences: vec!["A-W4".into()],
        frames: 2,
        width: 480,
        height: 320,
        fields: Default::default(),
        name: "kittest-review-hand".into(),
        ..stemmark::synthetic::SynthConfig::default()
    };
    stemmark::synthetic::generate_dataset(&config, &root, &|_, _| {}).unwrap();
    let dataset = Dataset::open(&root).unwrap();
    let seq = dataset.sequence("A-W4").unwrap();
    let truth: [&[([f64; 2], bool)]; 2] = [
        &[
            ([100.0, 100.0], false),
            ([200.0, 100.0], false),
            ([300.0, 100.0], false),
        ],
        &[([100.0, 200.0], false), ([300.0, 200.0], true)],
    ];
    let detections: [&[(f64, f64, f64)]; 2] = [
        &[
            (102.0, 100.0, 0.9),
            (50.0, 250.0, 0.7),
            (205.0, 100.0, 0.6),
            (101.0, 101.0, 0.5),
        ],
        &[
            (100.0, 205.0, 0.8),
            (302.0, 200.0, 0.65),
            (400.0, 300.0, 0.3),
        ],
    ];
    let pred = dir.path().join("pred-by-hand");
    for (k, frame) in seq.frames.iter().enumerate() {
        let mut ann = dataset.load_annotation(seq, frame).unwrap();
        let template = ann.plants[0].clone();
        ann.plants = truth[k]
            .iter()
            .zip(1u64..)
            .map(|((sep, uncertain), id)| stemmark::dataset::Plant {
                id,
                sep: *sep,
                polygon: None,
                uncertain: *uncertain,
                class: "sugar_beet".into(),
                ..template.clone()
            })
            .collect();
        ann.status = FrameStatus::Done;
        dataset.save_annotation(seq, frame, &ann).unwrap();
        let file = Predictions {
            schema_version: 1,
            sequence: "A-W4".into(),
            frame: frame.name.clone(),
            downsample: 2.0,
            source: None,
            seps: detections[k]
                .iter()
                .map(|&(x, y, score)| ScoredSep { x, y, score })
                .collect(),
            extra: Default::default(),
        };
        save_predictions(
            &pred.join("A-W4").join(format!("{}.json", frame.name)),
            &file,
        )
        .unwrap();
    }

    let mut h = open_with_predictions(&root, &pred);
    h.state_mut().set_review_cut(12.0, 0.0);
    h.step();
    let got = &h.state().review_outcomes().unwrap().evaluation;
    assert_eq!((got.tp, got.fp, got.fn_count, got.ignored), (3, 3, 1, 1));
    assert!((got.ap - 0.6875).abs() < 1e-12, "AP {}", got.ap);
    assert!((got.mad_px.unwrap() - 4.0).abs() < 1e-12);
    let rows = h.state().review_table().unwrap().unwrap();
    let row = rows.iter().find(|r| r.sequence == "A-W4").unwrap();
    assert!((row.ap - 0.6875).abs() < 1e-12, "table AP {}", row.ap);
    assert_eq!(row.n_gt, 4);

    // The score slider dragged from its left end to 55 % of its rail.
    let rail = h
        .get_by(|n| {
            n.role() == egui::accesskit::Role::Slider
                && n.label().as_deref() == Some("Score cut-off")
        })
        .rect();
    let from = egui::pos2(rail.left() + 2.0, rail.center().y);
    let to = egui::pos2(rail.left() + 0.55 * rail.width(), rail.center().y);
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    for k in 1..=10 {
        h.hover_at(from.lerp(to, k as f32 / 10.0));
        h.step();
    }
    h.drop_at(to);
    h.step();
    h.step();
    let (_, cut) = h.state().review_cut();
    assert!(cut > 0.5 && cut < 0.6, "the slider stopped at {cut}");
    let got = &h.state().review_outcomes().unwrap().evaluation;
    assert_eq!((got.tp, got.fp, got.fn_count, got.ignored), (3, 1, 1, 1));
    let counts: Vec<usize> = (0..2)
        .map(|f| h.state().review_counts(f).unwrap().errors())
        .collect();
    assert_eq!(
        counts,
        [2, 0],
        "frame 1: one FP and one FN; frame 2: none left"
    );
}

/// Review mode's "overall" and `stemmark eval`'s are one definition: the annotated frames with
/// predictions, pooled. With predictions for A-W4 only, E-W5's done frames are left out of
/// both; and the command line the panel shows gives its counts at its distance and cut-off.
#[test]
fn the_panel_s_counts_and_overall_equal_stemmark_eval_on_its_command_line() {
    use stemmark::synthetic::{SynthConfig, generate_dataset};
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into(), "E-W5".into()],
        frames: 2,
        width: 480,
        height: 320,
        fields: Default::default(),
        name: "kittest-overall".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &root, &|_, _| {}).unwrap();
    let pred = dir.path().join("pred");
    Cmd::cargo_bin("stemmark")
        .unwrap()
        .args(["predict", "--sequence", "A-W4"])
        .arg(&root)
        .arg("--out")
        .arg(&pred)
        .assert()
        .success();
    let mut h = open_with_predictions(&root, &pred);
    let rows = h.state().review_table().unwrap().unwrap();
    let overall = rows.iter().find(|r| r.sequence == "overall").unwrap();
    assert_eq!((overall.n_frames, overall.n_not_predicted), (2, 2));
    let (overall_ap, overall_frames) = (overall.ap, overall.n_frames);

    // The whole folder, as a user runs eval first: the same overall row.
    let report = eval_report(&root, &pred, &dir.path().join("all"));
    assert_eq!(
        report["overall"]["table"]["ap"].as_f64().unwrap(),
        overall_ap
    );
    assert_eq!(report["overall"]["n_frames"], overall_frames as u64);
    assert_eq!(report["overall"]["n_not_predicted"], 2);
    assert_eq!(report["sequences"].as_array().unwrap().len(), 1);

    for (t, cut) in [(12.0, 0.3), (40.0, 0.479), (7.5, 0.0)] {
        h.state_mut().set_review_cut(t, cut);
        h.step();
        let got = &h.state().review_outcomes().unwrap().evaluation;
        let counts = (got.tp, got.fp, got.fn_count, got.ignored);
        let args = h.state().review_eval_args().unwrap();
        assert!(args.contains(&"--cut-off".to_owned()), "{args:?}");
        let out = dir.path().join(format!("report-{t}-{cut}"));
        Cmd::cargo_bin("stemmark")
            .unwrap()
            .args(&args)
            .arg("--out")
            .arg(&out)
            .assert()
            .success();
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        let table = &report["sequences"][0]["table"];
        let count = |k: &str| table[k].as_u64().unwrap() as usize;
        assert_eq!(
            counts,
            (count("tp"), count("fp"), count("fn"), count("ignored")),
            "distance {t} px, cut-off {cut}: {args:?}"
        );
        assert_eq!(report["cut_off"].as_f64().unwrap(), cut);
    }
}

/// The PR plot's legend sits beside the plot (below it in a narrow panel), never over a curve:
/// with a comparison at 1280×720 and at 1600×1100, no legend entry overlaps the plot.
#[test]
fn the_pr_legend_leaves_the_plot_clear() {
    use egui_kittest::kittest::NodeT;
    use stemmark::gui::review::PR_PLOT_LABEL;
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 2);
    let pred_b = dir.path().join("pred-b");
    altered_copy(&root, &pred, &pred_b);
    for (width, height) in [(1280.0, 720.0), (1600.0, 1100.0)] {
        let mut h = open_with_predictions(&root, &pred);
        h.set_size(egui::vec2(width, height));
        open_second_folder(&mut h, &pred_b);
        h.state_mut()
            .set_review_compare(Some(SourceChoice::Folder(1)));
        h.step();
        h.step();
        let plot = h.get_by_label(PR_PLOT_LABEL).rect();
        let entries: Vec<_> = h
            .query_all_by_label_contains(" · AP ")
            .map(|n| (n.accesskit_node().value().unwrap_or_default(), n.rect()))
            .collect();
        // Four curves of A and B's at the chosen distance.
        assert_eq!(entries.len(), 5, "{width}×{height}: {entries:?}");
        assert!(
            entries.iter().any(|(name, _)| name.starts_with("B: ")),
            "{entries:?}"
        );
        for (name, rect) in &entries {
            assert!(
                !rect.intersects(plot),
                "{width}×{height}: legend entry {name} at {rect:?} over the plot {plot:?}"
            );
        }
        println!(
            "{width}×{height}: PR plot {:.0}×{:.0}",
            plot.width(),
            plot.height()
        );
        assert!(plot.width() > 150.0 && plot.height() > 60.0, "{plot:?}");
    }
}

/// At 1280×720 the review panel folds to its header row (Shift+F, or its button) and gives the
/// image the room; unfolded, it has its curves and Table I one at a time beside the controls.
#[test]
fn the_review_panel_folds_to_give_the_canvas_room() {
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 2);
    let mut h = open_with_predictions(&root, &pred);
    h.set_size(egui::vec2(1280.0, 720.0));
    h.step();
    h.step();
    let open = h.state().canvas_rect().unwrap().height();
    // Narrow: Table I is a tab beside the curves.
    h.get_by_label("Table I").click();
    h.step();
    h.step();
    assert!(h.query_by_label_contains("Table I at").is_some());
    h.get_by_label("Fold review panel").click();
    h.step();
    h.step();
    let folded = h.state().canvas_rect().unwrap().height();
    assert!(
        folded > open + 150.0,
        "canvas {open:.0} px high with the panel, {folded:.0} px folded"
    );
    // The header row stays, with the outcomes on the image.
    assert!(h.query_by_label("Compare with").is_some());
    assert!(h.state().review_outcomes().is_some());
    assert!(h.query_by_label("Unfold review panel").is_some());
    h.key_press_modifiers(egui::Modifiers::SHIFT, egui::Key::F);
    h.step();
    h.step();
    let unfolded = h.state().canvas_rect().unwrap().height();
    assert!((unfolded - open).abs() < 1.0, "{unfolded} against {open}");
    println!("canvas at 1280×720: {open:.0} px high, {folded:.0} px folded");
}

/// "Compare with" offers what can be compared before anything else is opened: the dataset's
/// cached model predictions and the folders opened before, read as B when chosen.
#[test]
fn compare_with_lists_cached_models_and_recent_folders() {
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path(), 2);
    let pred_b = dir.path().join("pred-b");
    altered_copy(&root, &pred, &pred_b);
    // What the workbench's cache keeps for a model: a predictions folder in the dataset.
    let cached = root.join(".stemmark/predictions/0123456789abcdef01234567");
    Cmd::cargo_bin("stemmark")
        .unwrap()
        .arg("predict")
        .arg(&root)
        .arg("--out")
        .arg(&cached)
        .assert()
        .success();
    let mut h = open_with_predictions(&root, &pred);
    h.state_mut()
        .set_recent_prediction_folders(vec![pred_b.clone()]);
    wait(&mut h, "the candidates", |a| {
        a.compare_candidates().len() == 2
    });

    h.get_by_label("Compare with").click();
    h.run();
    assert!(h.query_by_label("Choose a folder…").is_some());
    h.get_by_label_contains("Recent: pred-b").click();
    h.step();
    wait(&mut h, "B read", |a| {
        a.comparison().is_some() && !a.is_reading_predictions()
    });
    let c = h.state().comparison().unwrap();
    assert_eq!(h.state().source_label(c.source), "Folder: pred-b");
    assert!(c.sequence.is_some());
    // Opening it put it first among the recent folders, kept in the view settings.
    assert_eq!(
        h.state().recent_prediction_folders().first(),
        Some(&std::fs::canonicalize(&pred_b).unwrap())
    );

    h.get_by_label("Compare with").click();
    h.run();
    h.get_by_label("Cached: the built-in model (2 frames)")
        .click();
    h.step();
    wait(&mut h, "the cached predictions read", |a| {
        a.comparison().is_some_and(|c| {
            a.source_label(c.source)
                .contains("cached the built-in model")
        })
    });
    // Both are open now, so the drop-down no longer offers them as candidates.
    assert!(h.state().compare_candidates().is_empty());
    assert_eq!(h.state().review_folders().len(), 3);
}
