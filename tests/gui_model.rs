//! The model in the workbench, driven through egui_kittest on a synthetic dataset on disk: run
//! on the frame on screen (overlay, SEPs, cache across frame switches), a model refused on load
//! through the typed path, and a sequence run with progress, failures and cancel.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::path::{Path, PathBuf};
use std::time::Instant;

use egui::Modifiers;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use stemmark::annotate::FrameKey;
use stemmark::gui::{Source, Workbench};
use stemmark::synthetic::{SynthConfig, generate_dataset};
use support::gui::wait;

const WIDTH: u32 = 480;
const HEIGHT: u32 = 320;

/// One sequence, A-W4, of `frames` generated frames (with plants) of 480×320.
fn dataset(dir: &Path, frames: usize) -> PathBuf {
    let root = dir.join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames,
        width: WIDTH,
        height: HEIGHT,
        fields: Default::default(),
        name: "kittest-model".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &root, &|_, _| {}).unwrap();
    root
}

fn bad_model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/bad/models")
        .join(name)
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

fn messages(h: &Harness<'_, Workbench>) -> Vec<String> {
    h.state()
        .messages()
        .iter()
        .map(|m| m.text.clone())
        .collect()
}

fn press(h: &mut Harness<'_, Workbench>, modifiers: Modifiers, key: egui::Key) {
    h.key_press_modifiers(modifiers, key);
    h.step();
    h.step();
}

fn seps_label(n: usize) -> String {
    format!("{n} predicted SEP{}", if n == 1 { "" } else { "s" })
}

#[test]
fn run_model_on_the_frame_shows_its_overlay_and_seps_and_keeps_them() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path(), 2);
    let mut h = open(&root);
    let key = h.state().current_key().unwrap();
    assert!(h.state().prediction_of_current_frame().is_none());
    assert!(h.query_by_label("No prediction for this frame").is_some());

    // R runs the model on the frame on screen; the built-in model is loaded on first use.
    let started = Instant::now();
    press(&mut h, Modifiers::NONE, egui::Key::R);
    assert!(h.state().is_model_busy());
    wait(&mut h, "the prediction", |a| {
        !a.is_model_busy() && a.prediction_of_current_frame().is_some()
    });
    let model = h.state().model().unwrap().clone();
    eprintln!(
        "{} loaded in {:.0} ms and run on a {WIDTH}×{HEIGHT} frame: {:.0} ms in all, {} SEPs",
        model.origin,
        model.load_ms,
        started.elapsed().as_secs_f64() * 1e3,
        h.state().prediction_of_current_frame().unwrap().seps.len()
    );
    assert_eq!(model.origin, "the built-in model");
    assert!(model.builtin);
    let k = model.info.downsample;
    let prediction = h.state().prediction_of_current_frame().unwrap().clone();
    assert_eq!(prediction.origin, model.origin);
    assert_eq!(prediction.downsample, k);
    assert_eq!(
        (prediction.map_width, prediction.map_height),
        ((WIDTH / k) as usize, (HEIGHT / k) as usize)
    );
    assert_eq!(
        prediction.map_levels.len(),
        prediction.map_width * prediction.map_height
    );
    for sep in &prediction.seps {
        let p = sep.position;
        assert!(
            p.x >= 0.0 && p.y >= 0.0 && p.x <= f64::from(WIDTH) && p.y <= f64::from(HEIGHT),
            "{p:?}"
        );
        assert!((0.0..=1.0).contains(&sep.score), "{}", sep.score);
    }
    let n = prediction.seps.len();
    // The frame's plants are found: a predicted SEP within 12 mm (40 px) of an annotated one.
    let plants = h.state().current_annotation().unwrap().certain_seps();
    assert!(!plants.is_empty(), "the generator put plants on the frame");
    assert!(
        plants.iter().any(|plant| prediction
            .seps
            .iter()
            .any(|sep| sep.position.distance(*plant) <= 40.0)),
        "no predicted SEP near any of {plants:?}"
    );
    assert!(
        h.query_by_label(&seps_label(n)).is_some(),
        "the side panel counts the frame's SEPs"
    );
    assert!(h.query_by_label_contains("Inference ").is_some());
    assert!(h.query_by_label("the built-in model").is_some());
    assert!(h.state().prediction_overlay_on_screen());

    // Shift+O hides the overlay and the SEPs; again shows them.
    press(&mut h, Modifiers::SHIFT, egui::Key::O);
    assert!(!h.state().predictions_shown());
    assert!(!h.state().prediction_overlay_on_screen());
    press(&mut h, Modifiers::SHIFT, egui::Key::O);
    assert!(h.state().predictions_shown());
    assert!(h.state().prediction_overlay_on_screen());

    // Another frame has no prediction until run; back on this one, the cached one shows at once.
    let other = if key.frame == "000000" {
        egui::Key::N
    } else {
        egui::Key::P
    };
    press(&mut h, Modifiers::NONE, other);
    wait(&mut h, "the other frame", |a| {
        a.frame_on_screen() && a.current_key() != Some(key.clone())
    });
    assert!(h.state().prediction_of_current_frame().is_none());
    assert!(!h.state().prediction_overlay_on_screen());
    assert!(h.query_by_label("No prediction for this frame").is_some());
    let back = if other == egui::Key::N {
        egui::Key::P
    } else {
        egui::Key::N
    };
    press(&mut h, Modifiers::NONE, back);
    wait(&mut h, "the first frame again", |a| {
        a.frame_on_screen() && a.current_key() == Some(key.clone())
    });
    assert!(!h.state().is_model_busy(), "no second run");
    assert_eq!(h.state().prediction_of_current_frame(), Some(&prediction));
    assert!(h.state().prediction_overlay_on_screen());

    // The commands are in the Model menu and the help window.
    h.get_by_role_and_label(egui::accesskit::Role::Button, "Model")
        .click();
    h.step();
    h.step();
    assert!(
        h.query_all_by_label_contains("Run model on sequence")
            .count()
            >= 2,
        "in the menu and the side panel"
    );
    press(&mut h, Modifiers::NONE, egui::Key::F1);
    assert!(
        h.query_by_label(
            "Predict this frame's likelihood map and SEPs with the model, in the background"
        )
        .is_some()
    );
}

#[test]
fn a_model_that_breaks_the_contract_is_refused_and_another_replaces_the_predictions() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path(), 1);
    let mut h = open(&root);

    // A model with three input channels, typed into the model file field: refused, saying why.
    let bad = bad_model("three_channels.onnx");
    let field = h.get_by_label("Model file");
    field.focus();
    h.step();
    h.get_by_label("Model file")
        .type_text(&bad.display().to_string());
    h.step();
    // Esc leaves the field, so that the keys below reach the shortcuts.
    h.key_press(egui::Key::Escape);
    h.step();
    h.get_by_label("Load model…").click_accesskit();
    h.step();
    wait(&mut h, "the refusal", |a| {
        !a.is_model_busy()
            && a.messages()
                .iter()
                .any(|m| m.text.contains("Model not loaded"))
    });
    let refusal = messages(&h)
        .into_iter()
        .find(|m| m.contains("Model not loaded"))
        .unwrap_or_else(|| panic!("no refusal in {:?}", messages(&h)));
    assert!(refusal.contains("its input has 3 channels"), "{refusal}");
    assert!(refusal.contains("three_channels.onnx"), "{refusal}");
    assert!(
        h.query_by_label(&refusal).is_some(),
        "shown in the Messages"
    );
    assert!(h.state().model().is_none());

    // Nothing is broken: the built-in model still runs.
    press(&mut h, Modifiers::NONE, egui::Key::R);
    wait(&mut h, "the built-in model's prediction", |a| {
        !a.is_model_busy() && a.prediction_of_current_frame().is_some()
    });

    // A model that follows the contract replaces it and its predictions.
    h.state_mut()
        .set_model_path(&bad_model("tiny_valid.onnx").display().to_string());
    press(&mut h, Modifiers::COMMAND, egui::Key::M);
    wait(&mut h, "the tiny model", |a| !a.is_model_busy());
    let model = h.state().model().unwrap().clone();
    assert!(
        model.origin.ends_with("tiny_valid.onnx"),
        "{}",
        model.origin
    );
    assert!(!model.builtin);
    assert!(
        h.state().prediction_of_current_frame().is_none(),
        "predictions of another model are not shown"
    );
    assert!(!h.state().prediction_overlay_on_screen());
    press(&mut h, Modifiers::NONE, egui::Key::R);
    wait(&mut h, "the tiny model's prediction", |a| {
        !a.is_model_busy() && a.prediction_of_current_frame().is_some()
    });
    assert_eq!(
        h.state().prediction_of_current_frame().unwrap().origin,
        model.origin
    );

    // And back to the built-in model.
    press(&mut h, Modifiers::COMMAND | Modifiers::SHIFT, egui::Key::M);
    wait(&mut h, "the built-in model again", |a| !a.is_model_busy());
    assert!(h.state().model().unwrap().builtin);
    assert!(h.state().prediction_of_current_frame().is_none());
}

#[test]
fn a_sequence_run_counts_failures_and_stops_when_cancelled() {
    let dir = tempfile::tempdir().unwrap();
    let frames = 12;
    let root = dataset(dir.path(), frames);
    let mut h = open(&root);
    let last = FrameKey::new("A-W4", &format!("{:06}", frames - 1));
    // The model loaded first, so that the run below is under way when it is cancelled.
    press(&mut h, Modifiers::NONE, egui::Key::R);
    wait(&mut h, "the frame's prediction", |a| {
        !a.is_model_busy() && a.prediction_of_current_frame().is_some()
    });
    let on_screen = h.state().current_key().unwrap();
    assert_ne!(on_screen, last);

    // Start through the button, cancel through the progress display's button.
    h.get_by_label("Run model on sequence").click_accesskit();
    h.step();
    h.step();
    let run = h.state().model_run().expect("a run in progress");
    assert_eq!(
        run.total,
        frames - 1,
        "the frame already predicted is left out"
    );
    h.get_by_label("Cancel run").click_accesskit();
    h.step();
    wait(&mut h, "the run to stop", |a| !a.is_model_busy());
    let predicted = h.state().predicted_frames();
    assert!(
        predicted < frames,
        "the run went on to the end after cancel ({predicted} of {frames} predicted)"
    );
    assert!(h.state().prediction_of(&last).is_none());
    let outcome = h.state().model_run_outcome().unwrap().to_owned();
    assert!(
        outcome.starts_with("Cancelled the model run on A-W4 after")
            && outcome.contains(&format!("of {} frames", frames - 1)),
        "{outcome}"
    );
    assert!(
        h.query_all_by_label(&outcome).count() >= 2,
        "the side panel says so, and the messages"
    );

    // A frame whose NIR is missing fails, named; the run goes on and counts it.
    let nir = root.join(format!("sequences/A-W4/nir/{}.png", last.frame));
    std::fs::remove_file(&nir).unwrap();
    press(&mut h, Modifiers::SHIFT, egui::Key::R);
    assert!(h.state().model_run().is_some());
    wait(&mut h, "the whole run", |a| !a.is_model_busy());
    let outcome = h.state().model_run_outcome().unwrap().to_owned();
    let remaining = frames - predicted;
    assert!(
        outcome.starts_with(&format!("Ran the model on {remaining} frames of A-W4"))
            && outcome.contains(&format!("{} predicted, 1 failed", remaining - 1))
            && outcome.contains(&format!("{predicted} already predicted")),
        "{outcome}"
    );
    assert_eq!(h.state().predicted_frames(), frames - 1);
    assert!(h.state().prediction_of(&last).is_none());
    let failure = messages(&h)
        .into_iter()
        .find(|m| m.contains(&format!("Model not run on {last}")))
        .unwrap_or_else(|| panic!("no failure message in {:?}", messages(&h)));
    assert!(
        failure.contains(&nir.display().to_string()),
        "the message names the file: {failure}"
    );
}

/// Images another program replaced while the workbench is open (same size, other pixels): the
/// canvas shows the new ones within about a second and drops the old prediction, R and Shift+R
/// predict the new files, never the old decoded image or the stale prediction.
#[test]
fn images_replaced_on_disk_are_shown_and_predicted_anew() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path(), 3);
    let mut h = open(&root);
    press(&mut h, Modifiers::NONE, egui::Key::R);
    wait(&mut h, "the frame's prediction", |a| {
        !a.is_model_busy() && a.prediction_of_current_frame().is_some()
    });
    let key = h.state().current_key().unwrap();
    let old_image = h.state().image_on_screen().unwrap().rgb.clone();
    let old_seps = h
        .state()
        .prediction_of_current_frame()
        .unwrap()
        .seps
        .clone();

    // Frame 000000's files replaced by copies of 000002's, as a sync tool would.
    let files = |frame: &str| {
        ["rgb", "nir"].map(|sub| root.join(format!("sequences/A-W4/{sub}/{frame}.png")))
    };
    for (from, to) in files("000002").iter().zip(files("000000").iter()) {
        std::fs::copy(from, to).unwrap();
    }
    let new_image = stemmark::dataset::load_frame_image(&h.state().current_frame_files().unwrap())
        .unwrap()
        .rgb;
    assert_ne!(new_image, old_image);
    wait(&mut h, "the new image on the canvas", |a| {
        a.image_on_screen().is_some_and(|i| i.rgb == new_image)
    });
    assert!(
        h.state().prediction_of_current_frame().is_none(),
        "the old prediction is dropped"
    );
    assert!(
        messages(&h)
            .iter()
            .any(|m| m.contains(&format!("The images of {key} changed on disk"))),
        "{:?}",
        messages(&h)
    );
    press(&mut h, Modifiers::NONE, egui::Key::R);
    wait(&mut h, "the new prediction", |a| {
        !a.is_model_busy() && a.prediction_of_current_frame().is_some()
    });
    let new_seps = h
        .state()
        .prediction_of_current_frame()
        .unwrap()
        .seps
        .clone();
    assert_ne!(new_seps, old_seps, "predicted from the new files");

    // The whole sequence, then one predicted frame off screen replaced: Shift+R predicts that
    // one again instead of calling it already predicted.
    press(&mut h, Modifiers::SHIFT, egui::Key::R);
    wait(&mut h, "the run", |a| !a.is_model_busy());
    assert_eq!(h.state().predicted_frames(), 3);
    let off_screen = FrameKey::new("A-W4", "000001");
    let before = h.state().prediction_of(&off_screen).unwrap().seps.clone();
    for (from, to) in files("000000").iter().zip(files("000001").iter()) {
        std::fs::copy(from, to).unwrap();
    }
    press(&mut h, Modifiers::SHIFT, egui::Key::R);
    wait(&mut h, "the second run", |a| !a.is_model_busy());
    let outcome = h.state().model_run_outcome().unwrap().to_owned();
    assert!(
        outcome.starts_with("Ran the model on 1 frames of A-W4")
            && outcome.contains("2 already predicted"),
        "{outcome}"
    );
    assert!(
        messages(&h)
            .iter()
            .any(|m| m.contains("1 frame(s) of A-W4 changed on disk")),
        "{:?}",
        messages(&h)
    );
    let after = h.state().prediction_of(&off_screen).unwrap().seps.clone();
    assert_ne!(after, before);
    assert_eq!(
        after, new_seps,
        "000001 now holds 000002's pixels, as 000000 does"
    );
}

/// "Colours fit the map": the overlay's colour map ends at the map's own maximum (the legend
/// says it), so a model whose peaks stay low still shows; unticked, it ends at 1 again.
#[test]
fn the_overlay_colours_can_fit_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path(), 1);
    let mut h = open(&root);
    press(&mut h, Modifiers::NONE, egui::Key::R);
    wait(&mut h, "the frame's prediction", |a| {
        !a.is_model_busy() && a.prediction_overlay_on_screen()
    });
    assert_eq!(h.state().prediction_overlay_top(), 1.0);
    let highest = *h
        .state()
        .prediction_of_current_frame()
        .unwrap()
        .map_levels
        .iter()
        .max()
        .unwrap();
    h.get_by_label("Colours fit the map").click();
    h.step();
    h.step();
    assert_eq!(
        h.state().prediction_overlay_top(),
        f32::from(highest) / 255.0
    );
    h.get_by_label("Colours fit the map").click();
    h.step();
    h.step();
    assert_eq!(h.state().prediction_overlay_top(), 1.0);
}
