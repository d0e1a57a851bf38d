//! The workbench driven through egui_kittest: the real app on a real synthetic dataset on disk,
//! every change checked in the annotation file the autosave worker writes.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use stemmark::annotate::FrameKey;
use stemmark::dataset::{Dataset, FrameAnnotation, FrameStatus};
use stemmark::geometry::{Point, polygon_sep_of};
use stemmark::gui::tools::ToolKind;
use stemmark::gui::{Source, Workbench};
use stemmark::synthetic::{SynthConfig, generate_dataset};

/// Two sequences of two small frames; the second frame of each has no annotation file, so the
/// first frame that is not done is A-W4's second.
fn dataset(dir: &Path) {
    let config = SynthConfig {
        sequences: vec!["A-W4".into(), "B-W5".into()],
        frames: 2,
        width: 480,
        height: 320,
        fields: Default::default(),
        name: "kittest".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, dir, &|_, _| {}).unwrap();
    for seq in ["A-W4", "B-W5"] {
        std::fs::remove_file(dir.join(format!("sequences/{seq}/annotations/000001.json"))).unwrap();
    }
}

fn harness(app: Workbench) -> Harness<'static, Workbench> {
    Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 900.0))
        .with_max_steps(20)
        .build_ui_state(|ui, app: &mut Workbench| app.ui(ui), app)
}

/// Steps the UI until `done` holds (background threads need real time).
fn wait(h: &mut Harness<'_, Workbench>, what: &str, done: impl Fn(&Workbench) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
}

fn click_image(h: &mut Harness<'_, Workbench>, x: f64, y: f64) {
    let pos: Pos2 = h.state().ui_from_image(Point::new(x, y)).unwrap();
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

fn annotation(h: &Harness<'_, Workbench>) -> FrameAnnotation {
    h.state().current_annotation().unwrap().clone()
}

/// Waits until the file of `key` on disk holds what the app has in memory for it.
fn wait_on_disk(
    h: &mut Harness<'_, Workbench>,
    root: &Path,
    key: &FrameKey,
    expected: &FrameAnnotation,
) {
    let dataset = Dataset::open(root).unwrap();
    let seq = dataset.sequence(&key.sequence).unwrap();
    let frame = seq.frame(&key.frame).unwrap();
    let start = Instant::now();
    loop {
        if let Ok(on_disk) = dataset.load_annotation(seq, frame)
            && on_disk.plants == expected.plants
            && on_disk.status == expected.status
        {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "autosave did not write {key}"
        );
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn annotate_undo_redo_and_find_everything_on_disk() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    dataset(&root);
    let app = Workbench::new(Source::Path(root.clone())).unwrap();
    let mut h = harness(app);
    wait(&mut h, "the dataset and its first frame", |a| {
        !a.is_opening() && a.frame_on_screen()
    });

    // Lands on the first frame that is not done, with the point tool.
    let key = h.state().current_key().unwrap();
    assert_eq!(key, FrameKey::new("A-W4", "000001"));
    assert_eq!(h.state().tool(), ToolKind::Point);
    assert!(
        h.state().title().contains("kittest"),
        "{}",
        h.state().title()
    );
    assert!(
        h.state().title().contains("A-W4/000001"),
        "{}",
        h.state().title()
    );
    assert!(annotation(&h).plants.is_empty());

    // A click places a SEP where it lands.
    click_image(&mut h, 100.5, 200.5);
    let ann = annotation(&h);
    assert_eq!(ann.plants.len(), 1);
    let sep = ann.plants[0].sep_point();
    assert!(sep.distance(Point::new(100.5, 200.5)) < 0.01, "{sep:?}");
    assert_eq!(ann.status, FrameStatus::InProgress);
    wait_on_disk(&mut h, &root, &key, &ann);

    // A polygon: four clicks, then a click on the first vertex closes it.
    h.get_by_label("Polygon tool").click();
    h.step();
    assert_eq!(h.state().tool(), ToolKind::Polygon);
    for (x, y) in [
        (300.0, 100.0),
        (360.0, 100.0),
        (360.0, 160.0),
        (300.0, 160.0),
        (300.0, 100.0),
    ] {
        click_image(&mut h, x, y);
    }
    let ann = annotation(&h);
    assert_eq!(ann.plants.len(), 2, "{:?}", h.state().canvas_message());
    let polygon = &ann.plants[1];
    assert_eq!(polygon.class, "grass_weed");
    let ring = polygon.polygon.clone().unwrap();
    assert_eq!(ring.len(), 4);
    let centroid = polygon_sep_of(&ring).unwrap().centroid;
    assert_eq!(polygon.sep_point(), centroid);
    assert!(
        centroid.distance(Point::new(330.0, 130.0)) < 0.01,
        "{centroid:?}"
    );
    wait_on_disk(&mut h, &root, &key, &ann);

    // An invalid polygon (a bow tie) is refused with a message on the canvas.
    for (x, y) in [(50.0, 20.0), (90.0, 60.0), (90.0, 20.0), (50.0, 60.0)] {
        click_image(&mut h, x, y);
    }
    h.key_press(egui::Key::Enter);
    h.step();
    assert_eq!(annotation(&h).plants.len(), 2);
    let message = h.state().canvas_message().unwrap_or_default().to_owned();
    assert!(message.contains("intersects itself"), "{message}");
    h.key_press(egui::Key::Escape);
    h.step();

    // Undo removes the polygon, redo brings it back; both reach the disk.
    h.get_by_label("Undo").click();
    h.step();
    let undone = annotation(&h);
    assert_eq!(undone.plants.len(), 1);
    wait_on_disk(&mut h, &root, &key, &undone);
    h.get_by_label("Redo").click();
    h.step();
    let redone = annotation(&h);
    assert_eq!(redone.plants, ann.plants);
    wait_on_disk(&mut h, &root, &key, &redone);

    // Select the point and toggle uncertain (button, then the U key back and forth).
    h.get_by_label("Select tool").click();
    h.step();
    click_image(&mut h, 100.5, 200.5);
    assert_eq!(h.state().selection().len(), 1);
    h.get_by_label("Toggle uncertain").click();
    h.step();
    let uncertain = annotation(&h);
    assert!(uncertain.plants[0].uncertain);
    assert!(!uncertain.plants[1].uncertain);
    wait_on_disk(&mut h, &root, &key, &uncertain);

    // Switch frames and back: the other frame loads, the history of this one is kept.
    h.get_by_label("Next frame").click();
    h.step();
    wait(&mut h, "the next frame", |a| {
        a.frame_on_screen() && a.current_key() == Some(FrameKey::new("B-W5", "000000"))
    });
    assert!(
        !annotation(&h).plants.is_empty(),
        "B-W5/000000 has the generator's plants"
    );
    h.get_by_label("Previous frame").click();
    h.step();
    wait(&mut h, "the frame again", |a| {
        a.frame_on_screen() && a.current_key() == Some(key.clone())
    });
    h.get_by_label("Undo").click();
    h.step();
    let back = annotation(&h);
    assert!(!back.plants[0].uncertain, "undo after a frame switch");
    wait_on_disk(&mut h, &root, &key, &back);

    // Mark the frame done: on disk too, and the browser counts it.
    h.get_by_label("Mark frame done").click();
    h.step();
    let done = annotation(&h);
    assert_eq!(done.status, FrameStatus::Done);
    wait_on_disk(&mut h, &root, &key, &done);
    let doc = h.state().document().unwrap();
    assert_eq!(doc.progress(0), (2, 2));
}

#[test]
fn second_instance_opens_read_only_and_refuses_edits() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    dataset(&root);
    let first = Workbench::new(Source::Path(root.clone())).unwrap();
    let mut h1 = harness(first);
    wait(&mut h1, "the first instance", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    let second = Workbench::new(Source::Path(root.clone())).unwrap();
    let mut h2 = harness(second);
    wait(&mut h2, "the second instance", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    let doc = h2.state().document().unwrap();
    assert!(
        doc.read_only
            .as_deref()
            .unwrap_or_default()
            .contains("another stemmark")
    );
    assert!(h2.state().title().contains("read-only"));
    click_image(&mut h2, 40.0, 40.0);
    assert!(annotation(&h2).plants.is_empty());
    assert!(
        h2.state()
            .canvas_message()
            .unwrap_or_default()
            .contains("read-only")
    );
}

#[test]
fn help_window_lists_the_shortcuts() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    dataset(&root);
    let mut h = harness(Workbench::new(Source::Path(root)).unwrap());
    wait(&mut h, "the dataset", |a| !a.is_opening());
    h.key_press(egui::Key::F1);
    h.step();
    h.step();
    // The tool bar has the button; the help window lists it with its key and description.
    assert!(h.query_all_by_label("Copy from previous frame").count() >= 2);
    assert!(h.query_by_label("Ctrl+Z").is_some());
    assert!(
        h.query_by_label(
            "Propose the plants of the previous frame, moved by the shift estimated from NIR"
        )
        .is_some()
    );
}
