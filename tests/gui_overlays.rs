//! Review mode's maps driven through egui_kittest on a synthetic dataset on disk, with a
//! predictions folder written by the real `stemmark predict --save-maps`: "Prediction" shows the
//! folder's map, "Ground truth" is `ground_truth`'s rendering of the frame's annotations (again
//! after an edit), "Difference" is the one minus the other pixel for pixel, and a folder without
//! maps or with a map of another size is refused with a message.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::path::{Path, PathBuf};

use egui::{Event, Modifiers, PointerButton};
use egui_kittest::Harness;
use stemmark::geometry::Point;
use stemmark::gui::review::{MapChoice, ReviewMap, SourceChoice};
use stemmark::gui::{Command, Source, Workbench};
use support::gui::wait;

/// One sequence, A-W4, of two generated 480×320 frames, predicted by `stemmark predict
/// --save-maps`.
fn predicted_dataset(dir: &Path) -> (PathBuf, PathBuf) {
    support::gui::predicted_dataset(dir, "kittest-overlays", 2, true)
}

fn harness(app: Workbench) -> Harness<'static, Workbench> {
    support::gui::harness(app, 1400.0, 1000.0)
}

/// Opens the dataset, then each predictions folder through the review panel's typed path.
fn open_with_predictions(root: &Path, folders: &[&Path]) -> Harness<'static, Workbench> {
    let mut h = harness(Workbench::new(Source::Path(root.to_owned())).unwrap());
    wait(&mut h, "the dataset and its frame", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    for (i, folder) in folders.iter().enumerate() {
        h.state_mut()
            .set_review_folder(&folder.display().to_string());
        h.state_mut().queue(Command::OpenPredictions);
        wait(&mut h, "the predictions folder", |a| {
            !a.is_reading_predictions() && a.review_folders().len() == i + 1
        });
    }
    h.state_mut().set_review_source(SourceChoice::Folder(0));
    wait(&mut h, "the review", |a| a.review_outcomes().is_some());
    h
}

/// Waits for the review map of `choice` of what is on screen, and returns it.
fn map_of(h: &mut Harness<'_, Workbench>, choice: MapChoice) -> ReviewMap {
    h.state_mut().set_review_map(choice);
    wait(h, "the review map", |a| {
        a.review_map().is_some_and(|m| m.choice == choice)
    });
    h.state().review_map().unwrap().clone()
}

/// `ground_truth`'s rendering of the certain SEPs of the frame on screen (as the workbench holds
/// them) at the dataset's σ and the folder's downsampling of 2.
fn expected_ground_truth(h: &Harness<'_, Workbench>) -> Vec<f32> {
    let app = h.state();
    let meta = &app.document().unwrap().dataset.meta;
    let ann = app.current_annotation().unwrap();
    let sigma_px = meta.default_sigma_px * f64::from(meta.network_downsample) / 2.0;
    stemmark::ground_truth::render_downsampled(
        ann.image.width,
        ann.image.height,
        &ann.certain_seps(),
        sigma_px,
        2,
    )
    .unwrap()
    .iter()
    .copied()
    .collect()
}

fn click_image(h: &mut Harness<'_, Workbench>, at: Point) {
    let pos = h.state().ui_from_image(at).unwrap();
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

#[test]
fn prediction_ground_truth_and_difference_are_the_maps_they_name() {
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path());
    let mut h = open_with_predictions(&root, &[&pred]);
    let key = h.state().current_key().unwrap();
    let npy = pred.join(&key.sequence).join(format!("{}.npy", key.frame));
    let on_disk = stemmark::map_io::read_map(&npy).unwrap();
    let ann = h.state().current_annotation().unwrap().clone();
    let size = stemmark::ground_truth::downsampled_size(ann.image.width, ann.image.height, 2);

    // The default: the folder's own map, as the .npy holds it.
    let prediction = map_of(&mut h, MapChoice::Prediction);
    assert_eq!(prediction.source, npy.display().to_string());
    assert_eq!((prediction.width, prediction.height), size);
    assert_eq!(on_disk.dim(), (size.1, size.0));
    assert_eq!(prediction.downsample, 2.0);
    assert_eq!(
        prediction.values,
        on_disk.iter().copied().collect::<Vec<f32>>()
    );
    assert!(h.state().review_map_error().is_none());

    let truth = map_of(&mut h, MapChoice::GroundTruth);
    assert_eq!((truth.width, truth.height), size);
    assert_eq!(truth.values, expected_ground_truth(&h));
    assert!(truth.values.iter().any(|&v| v > 0.5), "the frame has SEPs");

    // The difference view chosen as a user does: the Map drop-down, then its entry.
    {
        use egui_kittest::kittest::Queryable;
        h.get_by_label("Map").click();
        h.run();
        h.get_by_label("Difference (prediction − ground truth)")
            .click();
        h.step();
    }
    assert_eq!(h.state().review_map_choice(), MapChoice::Difference);
    // V walks the maps: after the difference, no map, the prediction, the ground truth.
    for expected in [
        MapChoice::Off,
        MapChoice::Prediction,
        MapChoice::GroundTruth,
    ] {
        h.key_press(egui::Key::V);
        h.step();
        assert_eq!(h.state().review_map_choice(), expected);
    }
    h.state_mut().set_review_map(MapChoice::Difference);
    let difference = map_of(&mut h, MapChoice::Difference);
    assert_eq!((difference.width, difference.height), size);
    for ((d, p), g) in difference
        .values
        .iter()
        .zip(&prediction.values)
        .zip(&truth.values)
    {
        assert_eq!(*d, p - g);
    }
    let (row, col) = (size.1 / 2, size.0 / 3);
    assert_eq!(
        difference.value(row, col),
        Some(on_disk[[row, col]] - truth.value(row, col).unwrap())
    );

    // An SEP placed far from every other one: the ground truth follows the annotations.
    let (far, _) = truth
        .values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    let at = Point::new(
        ((far % size.0) as f64 + 0.5) * 2.0,
        ((far / size.0) as f64 + 0.5) * 2.0,
    );
    let before = ann.plants.len();
    h.state_mut().set_review_map(MapChoice::GroundTruth);
    h.step();
    click_image(&mut h, at);
    wait(&mut h, "the new SEP", |a| {
        a.current_annotation().unwrap().plants.len() == before + 1
    });
    let edited = map_of(&mut h, MapChoice::GroundTruth);
    assert_eq!(edited.values, expected_ground_truth(&h));
    assert_ne!(edited.values, truth.values);
    assert!(edited.value(far / size.0, far % size.0).unwrap() > 0.99);
}

#[test]
fn a_folder_without_maps_or_with_a_map_of_another_size_is_refused_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let (root, pred) = predicted_dataset(dir.path());
    // A copy without its maps, and one whose maps are 10×10.
    let copy = |name: &str, map: Option<&ndarray::Array2<f32>>| {
        let to = dir.path().join(name);
        std::fs::create_dir_all(to.join("A-W4")).unwrap();
        for entry in std::fs::read_dir(pred.join("A-W4")).unwrap() {
            let path = entry.unwrap().path();
            let target = to.join("A-W4").join(path.file_name().unwrap());
            if path.extension().is_some_and(|e| e == "json") {
                std::fs::copy(&path, &target).unwrap();
            } else if let Some(map) = map {
                stemmark::map_io::write_map(&target, map).unwrap();
            }
        }
        to
    };
    let without = copy("without-maps", None);
    let small = copy("small-maps", Some(&ndarray::Array2::zeros((10, 10))));
    let mut h = open_with_predictions(&root, &[&without, &small]);

    let refused = |h: &mut Harness<'_, Workbench>, choice: MapChoice, what: &str| {
        h.state_mut().set_review_map(choice);
        // One frame to ask for it: the refusal of the map before is not this one's.
        h.step();
        wait(h, "the refusal", |a| a.review_map_error().is_some());
        let text = h.state().review_map_error().unwrap().to_owned();
        assert!(text.contains(what), "{text}");
        assert!(h.state().review_map().is_none());
    };
    refused(&mut h, MapChoice::Prediction, "--save-maps");
    refused(&mut h, MapChoice::Difference, "--save-maps");
    // The ground truth needs no map.
    let truth = map_of(&mut h, MapChoice::GroundTruth);
    assert_eq!(truth.values, expected_ground_truth(&h));

    h.state_mut().set_review_source(SourceChoice::Folder(1));
    let shown = map_of(&mut h, MapChoice::Prediction);
    assert_eq!((shown.width, shown.height), (10, 10));
    refused(&mut h, MapChoice::Difference, "10×10");
}
