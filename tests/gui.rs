//! The workbench driven through egui_kittest: the real app on a real synthetic dataset on disk,
//! every change checked in the annotation file the autosave worker writes.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use stemmark::annotate::FrameKey;
use stemmark::dataset::{Dataset, FrameAnnotation, FrameStatus};
use stemmark::geometry::{Point, polygon_sep_of};
use stemmark::gui::tools::ToolKind;
use stemmark::gui::{JobKey, Source, Workbench};
use stemmark::synthetic::{SynthConfig, generate_dataset};

mod support;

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

/// The generated dataset in `dir/data`, opened and on screen.
fn open_generated(dir: &Path) -> (PathBuf, Harness<'static, Workbench>) {
    let root = dir.join("data");
    dataset(&root);
    let mut h = harness(Workbench::new(Source::Path(root.clone())).unwrap());
    wait(&mut h, "the dataset", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    (root, h)
}

fn harness(app: Workbench) -> Harness<'static, Workbench> {
    Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 900.0))
        .with_max_steps(20)
        .build_ui_state(|ui, app: &mut Workbench| app.ui(ui), app)
}

/// Steps the UI until `done` holds (background threads need real time).
fn wait(h: &mut Harness<'_, Workbench>, what: &str, done: impl Fn(&Workbench) -> bool) {
    wait_up_to(h, Duration::from_secs(60), what, done);
}

/// [`wait`] for work that takes minutes in a test build (generating the demo).
fn wait_long(h: &mut Harness<'_, Workbench>, what: &str, done: impl Fn(&Workbench) -> bool) {
    wait_up_to(h, Duration::from_secs(600), what, done);
}

fn wait_up_to(
    h: &mut Harness<'_, Workbench>,
    limit: Duration,
    what: &str,
    done: impl Fn(&Workbench) -> bool,
) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
}

/// After a click on "Import now" or "Export now": the job starts in that frame and runs in the
/// background until its outcome is in the dialog.
fn finish_transfer(h: &mut Harness<'_, Workbench>) {
    h.step();
    wait(h, "the import or export", |a| {
        !a.is_running(JobKey::Interchange)
    });
}

fn click_image(h: &mut Harness<'_, Workbench>, x: f64, y: f64) {
    let pos: Pos2 = h.state().ui_from_image(Point::new(x, y)).unwrap();
    h.event(Event::PointerMoved(pos));
    h.step();
    for pressed in [true, false] {
        primary(h, pos, pressed);
        h.step();
    }
}

/// Presses or releases the primary button at `pos` (in the next UI frame).
fn primary(h: &mut Harness<'_, Workbench>, pos: Pos2, pressed: bool) {
    h.event(Event::PointerButton {
        pos,
        button: PointerButton::Primary,
        pressed,
        modifiers: Modifiers::NONE,
    });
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
fn typing_a_note_is_one_undo_step() {
    let dir = tempfile::tempdir().unwrap();
    let (_, mut h) = open_generated(dir.path());
    click_image(&mut h, 40.0, 40.0);
    let id = annotation(&h).plants.last().unwrap().id;
    h.get_by_label("Select tool").click();
    h.step();
    click_image(&mut h, 40.0, 40.0);
    assert_eq!(h.state().selection().len(), 1);
    h.get_by_label("Note").focus();
    h.step();
    for key in ["a", "b", "c"] {
        h.get_by_label("Note").type_text(key);
        h.step();
    }
    let note = |h: &Harness<'_, Workbench>| {
        annotation(h)
            .plants
            .iter()
            .find(|p| p.id == id)
            .and_then(|p| p.note.clone())
    };
    assert_eq!(note(&h).as_deref(), Some("abc"));
    h.get_by_label("Undo").click();
    h.step();
    h.step();
    assert_eq!(note(&h), None, "one undo takes the whole note back");
    assert!(
        annotation(&h).plants.iter().any(|p| p.id == id),
        "and only the note: the plant stays"
    );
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
    // The annotation file as it is on disk, and the first instance's lock.
    let key = h2.state().current_key().unwrap();
    let path = h2
        .state()
        .document()
        .unwrap()
        .annotation_path(&key)
        .unwrap();
    let before = std::fs::read(&path).ok();
    let lock = root.join(stemmark::annotate::LOCK_FILE_NAME);
    let lock_before = std::fs::read(&lock).unwrap();
    assert!(
        String::from_utf8_lossy(&lock_before).contains(&std::process::id().to_string()),
        "the lock names the process holding it"
    );
    click_image(&mut h2, 40.0, 40.0);
    assert!(annotation(&h2).plants.is_empty());
    assert!(
        h2.state()
            .canvas_message()
            .unwrap_or_default()
            .contains("read-only")
    );
    // Longer than the autosave's debounce: nothing is written, the lock stays the first's.
    for _ in 0..20 {
        h2.step();
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(
        std::fs::read(&path).ok(),
        before,
        "the read-only instance wrote"
    );
    drop(h2);
    assert_eq!(std::fs::read(&lock).unwrap(), lock_before);
    drop(h1);
    assert!(!lock.exists(), "the first instance releases its lock");
}

/// The generated dataset open, with one SEP clicked at (40, 40) on the frame on screen and
/// saved.
fn open_with_one_sep(dir: &Path) -> (PathBuf, Harness<'static, Workbench>, FrameKey) {
    let (root, mut h) = open_generated(dir);
    let key = h.state().current_key().unwrap();
    click_image(&mut h, 40.0, 40.0);
    let saved = annotation(&h);
    wait_on_disk(&mut h, &root, &key, &saved);
    (root, h, key)
}

/// Writes `plants` into the annotation file of `key` as another program would.
fn edit_on_disk(h: &Harness<'_, Workbench>, key: &FrameKey, plants: serde_json::Value) {
    let path = h.state().document().unwrap().annotation_path(key).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    json["plants"] = plants;
    std::fs::write(&path, serde_json::to_vec_pretty(&json).unwrap()).unwrap();
}

#[test]
fn a_file_changed_on_disk_is_a_conflict_the_user_resolves() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h, key) = open_with_one_sep(dir.path());

    // Another program empties the file; the next edit is not written over it.
    let conflict = |h: &mut Harness<'_, Workbench>, x: f64| {
        edit_on_disk(h, &key, serde_json::json!([]));
        click_image(h, x, 60.0);
        wait(h, "the conflict", |a| {
            a.document().is_some_and(|d| !d.conflicts().is_empty())
        });
    };
    conflict(&mut h, 60.0);
    assert!(h.query_by_label("Keep mine").is_some());
    let path = h.state().document().unwrap().annotation_path(&key).unwrap();
    let theirs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(
        theirs["plants"],
        serde_json::json!([]),
        "not overwritten yet"
    );

    // Keep mine: the file gets the version in memory.
    let mine = annotation(&h);
    assert_eq!(mine.plants.len(), 2);
    h.get_by_label("Keep mine").click();
    h.step();
    wait_on_disk(&mut h, &root, &key, &mine);
    assert!(h.state().document().unwrap().conflicts().is_empty());

    // Reload from disk: the memory gets the file's version, and its history goes.
    conflict(&mut h, 80.0);
    h.get_by_label("Reload from disk").click();
    h.step();
    wait(&mut h, "the reload", |a| {
        a.current_annotation()
            .is_some_and(|ann| ann.plants.is_empty())
    });
    assert!(h.state().all_saved());
    h.get_by_label("Undo").click();
    h.step();
    assert!(
        annotation(&h).plants.is_empty(),
        "nothing to undo after a reload"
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

/// The app on a fresh test dataset under `dir`, its first frame on screen.
fn open_app(dir: &Path) -> (std::path::PathBuf, Harness<'static, Workbench>) {
    let root = dir.join("data");
    dataset(&root);
    let mut h = harness(Workbench::new(Source::Path(root.clone())).unwrap());
    wait(&mut h, "the dataset", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    (root, h)
}

/// The split dialog's plan preview of its current settings (planned in a job), which must be a
/// plan.
fn plan_preview(h: &mut Harness<'_, Workbench>) -> stemmark::gui::transfer::PlanPreview {
    wait_preview(h);
    h.state()
        .split_dialog()
        .preview()
        .cloned()
        .unwrap()
        .unwrap()
}

/// Waits until the split dialog's preview is of its current settings.
fn wait_preview(h: &mut Harness<'_, Workbench>) {
    h.step();
    wait(h, "the export's preview", |a| {
        !a.is_running(JobKey::SplitPreview)
    });
}

/// Opens a File menu entry as a user would.
fn file_menu(h: &mut Harness<'_, Workbench>, entry: &str) {
    h.get_by_label("File").click();
    for _ in 0..4 {
        h.step();
    }
    h.get_by_label_contains(entry).click();
    // The command runs after the frame; a new window is laid out in the frame after that.
    for _ in 0..4 {
        h.step();
    }
}

/// Waits until the split dialog has read the dataset's `splits.json` (in a job) into its
/// assignment.
fn wait_splits_read(h: &mut Harness<'_, Workbench>) {
    wait(h, "splits.json to be read", |a| {
        !a.is_running(JobKey::SplitsRead)
    });
}

fn wait_export(h: &mut Harness<'_, Workbench>) -> String {
    wait(h, "the export to finish", |a| {
        !a.is_running(JobKey::SplitExport)
    });
    h.state()
        .split_dialog()
        .outcome
        .clone()
        .map(|(_, text)| text)
        .unwrap_or_default()
}

fn manifest_lines(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("manifest.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn export_split_dialog_plans_from_memory_and_exports_in_the_background() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h) = open_app(dir.path());

    file_menu(&mut h, "Export split…");
    assert!(h.state().split_dialog().open);
    wait_splits_read(&mut h);
    // Every sequence starts unassigned (the dataset has no splits.json): nothing to export.
    let preview = h.state().split_dialog().preview().cloned().unwrap();
    let error = preview.unwrap_err();
    assert!(error.contains("at least one sequence"), "{error}");

    // A-W4 into train, B-W5 into test: one radio button per sequence and split.
    h.get_all_by_label("Train").next().unwrap().click();
    h.step();
    h.get_all_by_label("Test").nth(1).unwrap().click();
    h.step();
    h.step();
    // The test frames are small: small samples.
    {
        let d = h.state_mut().split_dialog_mut();
        d.options.augment.crop_size = 96;
        d.options.augment.rotations = 2;
        d.options.augment.mirrors = 2;
        d.options.augment.crops = 3;
    }
    h.step();
    let preview = plan_preview(&mut h);
    assert_eq!(preview.splits.len(), 2);
    assert_eq!((preview.splits[0].frames, preview.splits[1].frames), (1, 1));
    assert_eq!(preview.samples, 24);
    assert_eq!(preview.left_out, 2);

    // Marking the frame on screen done (M) counts at once, before autosave has written it.
    h.key_press(egui::Key::M);
    h.step();
    h.step();
    let preview = plan_preview(&mut h);
    assert_eq!(preview.splits[0].frames, 2, "{preview:?}");
    assert_eq!(preview.samples, 36);
    assert!(h.query_by_label("36 samples").is_some());

    let out = dir.path().join("export");
    h.state_mut().split_dialog_mut().out = out.display().to_string();
    h.step();
    h.get_by_label("Export").click();
    h.step();
    // The job started in that frame; its result is collected in a later one.
    assert!(h.state().is_running(JobKey::SplitExport));
    let outcome = wait_export(&mut h);
    assert!(outcome.contains("Exported 36 samples"), "{outcome}");
    let lines = manifest_lines(&out);
    assert_eq!(lines.len(), 36);
    let train = lines.iter().filter(|l| l["split"] == "train").count();
    assert_eq!(train, 24);
    assert!(
        lines
            .iter()
            .all(|l| l["sequence"] != "B-W5" || l["split"] == "test")
    );
    let id = lines[0]["id"].as_str().unwrap();
    for kind in ["input", "gt", "mask"] {
        assert!(out.join(format!("train/{id}.{kind}.npy")).is_file());
    }
    let description: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("export.json")).unwrap()).unwrap();
    assert_eq!(description["complete"], true);

    // The splits can be kept with the dataset for `stemmark export --from-splits`.
    h.get_by_label("Save to splits.json").click();
    h.step();
    wait(&mut h, "splits.json to be written", |a| {
        !a.is_running(JobKey::SplitsSave)
    });
    let outcome = h.state().split_dialog().outcome.clone().unwrap();
    assert!(
        outcome.1.starts_with("Saved the splits into"),
        "{outcome:?}"
    );
    let splits: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("splits.json")).unwrap()).unwrap();
    assert_eq!(splits["train"], serde_json::json!(["A-W4"]));
    assert_eq!(splits["test"], serde_json::json!(["B-W5"]));
    assert!(
        splits.get("val").is_none(),
        "an unused split is left out: {splits}"
    );
    let from_file = stemmark::export::read_splits_file(&root).unwrap();
    let dataset = Dataset::open(&root).unwrap();
    let options = h.state().split_dialog().options.clone();
    stemmark::export::plan(&dataset, &from_file, &options).unwrap();
}

#[test]
fn the_split_dialog_reads_the_datasets_splits_json() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h) = open_app(dir.path());
    std::fs::write(
        root.join("splits.json"),
        r#"{"train": ["B-W5"], "test": ["A-W4", "Z-W9"]}"#,
    )
    .unwrap();

    file_menu(&mut h, "Export split…");
    wait_splits_read(&mut h);
    let d = h.state().split_dialog();
    use stemmark::export::Split;
    assert_eq!(
        d.assignment,
        vec![
            ("A-W4".to_owned(), Some(Split::Test)),
            ("B-W5".to_owned(), Some(Split::Train)),
        ]
    );
    // A sequence the dataset does not have is left out, and the dialog says so.
    let (level, text) = d.outcome.clone().unwrap();
    assert_eq!(level, stemmark::gui::messages::Level::Warning);
    assert!(text.contains("Z-W9"), "{text}");
    // The preview follows the splits read.
    h.step();
    let preview = plan_preview(&mut h);
    assert_eq!(preview.splits.len(), 2, "{preview:?}");
}

#[test]
fn a_cancelled_export_resumes_when_run_again() {
    let dir = tempfile::tempdir().unwrap();
    let (_root, mut h) = open_app(dir.path());
    h.key_press_modifiers(Modifiers::COMMAND, egui::Key::E);
    h.step();
    assert!(h.state().split_dialog().open);
    wait_splits_read(&mut h);
    let out = dir.path().join("export");
    {
        let d = h.state_mut().split_dialog_mut();
        d.assignment[0].1 = Some(stemmark::export::Split::Train);
        d.assignment[1].1 = Some(stemmark::export::Split::Test);
        d.options.augment.crop_size = 64;
        d.options.augment.crops = 40;
        d.options.include_unfinished = true;
        d.out = out.display().to_string();
    }
    wait_preview(&mut h);
    let total = h
        .state()
        .split_dialog()
        .preview()
        .cloned()
        .unwrap()
        .unwrap()
        .samples;
    assert_eq!(total, 4 * 8 * 2 * 40);
    h.state_mut().start_split_export();
    h.state_mut().cancel_split_export();
    h.step();
    let outcome = wait_export(&mut h);
    assert!(outcome.contains("cancelled"), "{outcome}");
    let partial = manifest_lines(&out).len();
    assert!(partial < total, "{partial} of {total}");

    h.get_by_label("Export").click();
    h.step();
    let outcome = wait_export(&mut h);
    // The rerun keeps what the cancelled run wrote: it resumes, it does not start over.
    assert!(
        outcome.contains(&format!(
            "Exported {total} samples into {} in",
            out.display()
        )) && outcome.contains(&format!(
            "({} written now, {partial} already there)",
            total - partial
        )),
        "{outcome}"
    );
    assert_eq!(manifest_lines(&out).len(), total);
}

#[test]
fn import_and_export_annotations_through_the_dialog() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h) = open_app(dir.path());
    let key = h.state().current_key().unwrap();
    assert_eq!(key, FrameKey::new("A-W4", "000001"));

    // A LabelMe file for the frame on screen, one for a frame the generator annotated.
    let input = dir.path().join("labelme/A-W4");
    std::fs::create_dir_all(&input).unwrap();
    let labelme = |frame: &str, shape: &str| {
        serde_json::json!({
            "version": "5.4.1", "flags": {}, "imagePath": format!("{frame}.png"),
            "imageWidth": 480, "imageHeight": 320, "imageData": null,
            "shapes": [
                {"label": "sugar_beet", "shape_type": shape, "points": [[50.25, 60.75]],
                 "group_id": null, "flags": {"uncertain": true}},
                {"label": "grass_weed", "shape_type": "polygon",
                 "points": [[200, 100], [260, 100], [260, 160], [200, 160]],
                 "group_id": null, "flags": {}}
            ]
        })
        .to_string()
    };
    std::fs::write(input.join("000001.json"), labelme("000001", "point")).unwrap();

    file_menu(&mut h, "Import…");
    assert!(h.state().interchange().open);
    h.state_mut().interchange_mut().path = input.display().to_string();
    h.step();
    h.get_by_label("Import now").click();
    finish_transfer(&mut h);
    let ann = annotation(&h);
    let outcome = h.state().interchange().outcome.clone().unwrap().1;
    assert_eq!(ann.plants.len(), 2, "{outcome}");
    assert!(ann.plants[0].uncertain);
    assert_eq!(ann.plants[0].sep_point(), Point::new(50.25, 60.75));
    assert_eq!(ann.plants[1].sep_point(), Point::new(230.0, 130.0));
    assert_eq!(ann.status, FrameStatus::Done);
    wait_on_disk(&mut h, &root, &key, &ann);

    // Importing again is refused until "Replace existing annotations" is ticked.
    h.get_by_label("Import now").click();
    finish_transfer(&mut h);
    let outcome = h.state().interchange().outcome.clone().unwrap().1;
    assert!(outcome.contains("already have annotations"), "{outcome}");
    // A shape we do not support names the file and writes nothing.
    std::fs::write(input.join("000001.json"), labelme("000001", "rectangle")).unwrap();
    h.get_by_label("Replace existing annotations").click();
    h.get_by_label("Import now").click();
    finish_transfer(&mut h);
    let outcome = h.state().interchange().outcome.clone().unwrap().1;
    assert!(
        outcome.contains("rectangle") && outcome.contains("000001.json"),
        "{outcome}"
    );
    assert_eq!(annotation(&h), ann);

    // The import is one undo step of the frame.
    h.get_by_label("Undo").click();
    h.step();
    let undone = annotation(&h);
    assert!(
        undone.plants.is_empty(),
        "{:?} {:?}",
        h.state().canvas_message(),
        h.state()
            .messages()
            .iter()
            .map(|m| &m.text)
            .collect::<Vec<_>>()
    );
    wait_on_disk(&mut h, &root, &key, &undone);
    h.get_by_label("Redo").click();
    h.step();

    // Export as each format into new folders: the files hold what is in memory.
    // (COCO keypoints are pixel indices: the SEP minus half a pixel.)
    for (format, label, file, x, y) in [
        (
            "labelme",
            "LabelMe JSON",
            "A-W4/000001.json",
            "50.25",
            "60.75",
        ),
        ("coco", "COCO JSON", "A-W4.json", "49.75", "60.25"),
        (
            "cvat",
            "CVAT for images 1.1 XML",
            "A-W4.xml",
            "50.25",
            "60.75",
        ),
    ] {
        file_menu(&mut h, "Export…");
        h.get_by_label(label).click();
        let out = dir.path().join(format!("out-{format}"));
        h.state_mut().interchange_mut().path = out.display().to_string();
        h.step();
        h.get_by_label("Export now").click();
        finish_transfer(&mut h);
        let outcome = h.state().interchange().outcome.clone().unwrap().1;
        assert!(outcome.contains("Exported 4 frames"), "{outcome}");
        let text = std::fs::read_to_string(out.join(file)).unwrap();
        assert!(text.contains(x) && text.contains(y), "{format}: {text}");
        // Into a folder that is not empty: refused.
        h.get_by_label("Export now").click();
        finish_transfer(&mut h);
        let outcome = h.state().interchange().outcome.clone().unwrap().1;
        assert!(outcome.contains("not empty"), "{outcome}");
    }
}

#[test]
fn a_plantcentroids_dataset_opens_read_only_and_save_as_converts_it() {
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("plantcentroids");
    let seq = source.join("A_W4");
    for sub in ["rgb_undistorted", "nir", "label_sparse"] {
        std::fs::create_dir_all(seq.join(sub)).unwrap();
    }
    for name in ["0001", "0002"] {
        image::RgbImage::from_pixel(64, 48, image::Rgb([90, 70, 50]))
            .save(seq.join(format!("rgb_undistorted/{name}.png")))
            .unwrap();
        image::GrayImage::from_pixel(64, 48, image::Luma([80]))
            .save(seq.join(format!("nir/{name}.png")))
            .unwrap();
        let mut label = image::GrayImage::new(64, 48);
        label.put_pixel(10, 20, image::Luma([255]));
        label.put_pixel(40, 5, image::Luma([255]));
        label
            .save(seq.join(format!("label_sparse/{name}.png")))
            .unwrap();
    }
    let files_of = |root: &Path| -> BTreeMap<PathBuf, Vec<u8>> {
        let mut files = BTreeMap::new();
        let mut todo = vec![root.to_path_buf()];
        while let Some(dir) = todo.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    todo.push(path);
                } else {
                    files.insert(path.clone(), std::fs::read(&path).unwrap());
                }
            }
        }
        files
    };
    let source_files = files_of(&source);
    let mut h = harness(Workbench::new(Source::Path(source.clone())).unwrap());
    wait(&mut h, "the plantcentroids dataset", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    assert!(
        h.state().title().contains("read-only"),
        "{}",
        h.state().title()
    );
    click_image(&mut h, 30.0, 30.0);
    assert_eq!(annotation(&h).plants.len(), 2, "the click is refused");

    // Save as… writes our format and opens it, editable, with the same SEPs.
    let target = dir.path().join("converted");
    h.state_mut()
        .set_save_as_folder(&target.display().to_string());
    file_menu(&mut h, "Save as… Ctrl");
    wait(&mut h, "the converted dataset", |a| {
        !a.is_opening()
            && a.frame_on_screen()
            && a.document().is_some_and(|d| d.read_only.is_none())
    });
    let doc = h.state().document().unwrap();
    assert_eq!(doc.dataset.root, target);
    let converted = Dataset::open(&target).unwrap();
    assert_eq!(converted.frame_count(), 2);
    let seq = &converted.sequences[0];
    let ann = converted.load_annotation(seq, &seq.frames[0]).unwrap();
    let seps: Vec<[f64; 2]> = ann.plants.iter().map(|p| p.sep).collect();
    assert_eq!(seps, [[40.5, 5.5], [10.5, 20.5]]);
    let key = h.state().current_key().unwrap();
    click_image(&mut h, 30.0, 30.0);
    let edited = annotation(&h);
    assert_eq!(edited.plants.len(), 3);
    wait_on_disk(&mut h, &target, &key, &edited);
    // The source is untouched: the same files with the same bytes, no lock, no state file.
    assert_eq!(files_of(&source), source_files);
}

/// Presses and releases the primary button at each image point, all in one UI frame.
fn clicks_in_one_frame(h: &mut Harness<'_, Workbench>, points: &[(f64, f64)]) {
    for &(x, y) in points {
        let pos: Pos2 = h.state().ui_from_image(Point::new(x, y)).unwrap();
        h.event(Event::PointerMoved(pos));
        for pressed in [true, false] {
            primary(h, pos, pressed);
        }
    }
    h.step();
}

#[test]
fn two_clicks_in_one_frame_are_two_seps() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h) = open_generated(dir.path());
    let key = h.state().current_key().unwrap();
    assert!(annotation(&h).plants.is_empty());
    clicks_in_one_frame(&mut h, &[(100.5, 120.5), (220.5, 140.5)]);
    let ann = annotation(&h);
    let seps: Vec<Point> = ann.plants.iter().map(|p| p.sep_point()).collect();
    assert_eq!(seps.len(), 2, "{seps:?}");
    assert!(
        seps[0].distance(Point::new(100.5, 120.5)) < 0.01,
        "{seps:?}"
    );
    assert!(
        seps[1].distance(Point::new(220.5, 140.5)) < 0.01,
        "{seps:?}"
    );
    wait_on_disk(&mut h, &root, &key, &ann);

    // A double click on one spot (both in one frame) is one SEP, not two stacked ones: the
    // second press finds the plant the first placed.
    clicks_in_one_frame(&mut h, &[(300.5, 60.5), (300.5, 60.5)]);
    assert_eq!(annotation(&h).plants.len(), 3);
    // Each click is its own undo step.
    for left in [2, 1] {
        h.get_by_label("Undo").click();
        h.step();
        assert_eq!(annotation(&h).plants.len(), left);
    }
}

#[test]
fn a_frame_changed_on_disk_off_screen_is_offered_for_reload_and_keep_both_merges() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h, key) = open_with_one_sep(dir.path());
    // Off the frame, another program adds a plant to it (and keeps ours, moved by 0.5 px).
    h.state_mut().queue(stemmark::gui::Command::NextFrame);
    h.step();
    assert_ne!(h.state().current_key().unwrap(), key);
    edit_on_disk(
        &h,
        &key,
        serde_json::json!([
            {"id": 1, "class": "sugar_beet", "sep": [40.5, 40.0]},
            {"id": 2, "class": "dicot_weed", "sep": [200.0, 100.0]},
        ]),
    );
    // Back on it: the change is found at once, not at the next edit.
    h.state_mut().queue(stemmark::gui::Command::PreviousFrame);
    h.step();
    assert_eq!(h.state().current_key().unwrap(), key);
    wait(&mut h, "the change on disk", |a| {
        a.document().is_some_and(|d| d.conflicts().contains(&key))
    });
    h.get_by_label("Keep both").click();
    h.step();
    // The file is read in a job; the union is applied when it is in.
    wait(&mut h, "keep both", |a| {
        a.document().is_some_and(|d| !d.conflicts().contains(&key))
    });
    let both = annotation(&h);
    let seps: Vec<Point> = both.plants.iter().map(|p| p.sep_point()).collect();
    assert_eq!(seps.len(), 2, "the 0.5 px apart plants are one: {seps:?}");
    let near = |p: Point| seps.iter().any(|s| s.distance(p) < 0.01);
    assert!(near(Point::new(40.0, 40.0)), "mine kept: {seps:?}");
    assert!(near(Point::new(200.0, 100.0)), "theirs added: {seps:?}");
    wait_on_disk(&mut h, &root, &key, &both);
    assert!(h.state().document().unwrap().conflicts().is_empty());

    // Reload from disk, then a new session: the reloaded file is not reported as changed.
    edit_on_disk(&h, &key, serde_json::json!([]));
    let window_back = egui::Event::WindowFocused(true);
    h.event(window_back);
    h.step();
    wait(&mut h, "the change found on focus", |a| {
        a.document().is_some_and(|d| d.conflicts().contains(&key))
    });
    h.get_by_label("Reload from disk").click();
    h.step();
    wait(&mut h, "the reload", |a| {
        a.document().is_some_and(|d| !d.conflicts().contains(&key))
    });
    assert!(annotation(&h).plants.is_empty());
    drop(h);
    let doc = stemmark::annotate::Document::open(&root, &Default::default()).unwrap();
    assert!(
        doc.notices().iter().all(|n| !n.contains("changed on disk")),
        "{:?}",
        doc.notices()
    );
}

#[cfg(unix)]
#[test]
fn a_read_only_annotation_file_is_not_written_and_the_status_bar_says_so() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h, key) = open_with_one_sep(dir.path());
    let path = h.state().document().unwrap().annotation_path(&key).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o444)).unwrap();
    let before = std::fs::read(&path).unwrap();
    click_image(&mut h, 80.0, 40.0);
    wait(&mut h, "the refusal", |a| {
        a.messages().iter().any(|m| m.text.contains("read-only"))
    });
    // Past several retries: the file is untouched, said once, and the status bar keeps it.
    for _ in 0..30 {
        h.step();
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "a read-only file was written"
    );
    let said = h
        .state()
        .messages()
        .iter()
        .filter(|m| m.text.contains("read-only"))
        .count();
    assert_eq!(said, 1, "{:?}", h.state().messages());
    assert!(
        h.query_by_label("Not saved: read-only file (1 frame)")
            .is_some()
    );
    // Writable again: the edit is saved and the status bar is back to normal.
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
    let second = annotation(&h);
    wait_on_disk(&mut h, &root, &key, &second);
    wait(&mut h, "the status bar", |a| a.all_saved());
    assert!(h.query_by_label("All changes saved").is_some());
}

#[test]
fn the_demo_shows_its_first_frames_first_and_the_rest_joins_in_the_background() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo");
    let mut h = harness(Workbench::new(Source::Demo(demo.clone())).unwrap());
    wait_long(&mut h, "the demo's first part", |a| !a.is_opening());
    assert!(h.state().document().is_some(), "{:?}", h.state().messages());
    wait(&mut h, "the demo's first frame", Workbench::frame_on_screen);
    // On screen with only the first part, while the rest is generated (which takes far longer
    // than showing a frame, unless the generation keeps the frame from showing): the first
    // sequence's examples and first frame to do.
    let key = h.state().current_key().unwrap();
    assert_eq!(key, FrameKey::new("A-W4", "000002"));
    assert!(h.state().is_completing_demo());
    let doc = h.state().document().unwrap();
    assert_eq!(doc.dataset.sequences.len(), 1);
    assert_eq!(doc.dataset.frame_count(), 3);
    assert!(
        h.query_by_label_contains("Generating the demo").is_some(),
        "the status bar shows the progress"
    );
    // An edit meanwhile is kept when the rest arrives.
    click_image(&mut h, 300.5, 200.5);
    let mine = annotation(&h);
    assert_eq!(mine.plants.len(), 1);
    wait_long(&mut h, "the rest of the demo", |a| !a.is_completing_demo());
    let doc = h.state().document().unwrap();
    assert_eq!(doc.dataset.sequences.len(), 5);
    assert_eq!(doc.dataset.frame_count(), 5 * 12);
    assert_eq!(h.state().current_key().unwrap(), key);
    assert_eq!(annotation(&h).plants, mine.plants);
    wait_on_disk(&mut h, &demo, &key, &mine);
    assert!(!demo.join(".stemmark-demo-incomplete").exists());
    assert!(
        h.state().messages().iter().any(|m| m
            .text
            .starts_with("The demo is complete: 5 sequences, 57 frames added")),
        "{:?}",
        h.state().messages()
    );
    // The frames added are this session's own: nothing to report at the next start.
    drop(h);
    let doc = stemmark::annotate::Document::open(&demo, &Default::default()).unwrap();
    assert!(doc.notices().is_empty(), "{:?}", doc.notices());
    assert_eq!(doc.dataset.frame_count(), 60);
}

/// The tool bar's commands, as its buttons are labelled.
const TOOLBAR: [&str; 13] = [
    "Point tool",
    "Polygon tool",
    "Select tool",
    "Undo",
    "Redo",
    "Previous frame",
    "Next frame",
    "Toggle uncertain",
    "Mark frame done",
    "Copy from previous frame",
    "Zoom to fit",
    "Zoom 1:1",
    "Shortcuts",
];

/// Steps the UI through a scroll animation.
fn settle(h: &mut Harness<'_, Workbench>) {
    for _ in 0..40 {
        h.step();
    }
}

/// The workbench on `root` in a window of `size`, its frame on screen.
fn open_at(root: &Path, size: egui::Vec2) -> Harness<'static, Workbench> {
    let app = Workbench::new(Source::Path(root.to_owned())).unwrap();
    let mut h = Harness::builder()
        .with_size(size)
        .with_max_steps(20)
        .build_ui_state(|ui, app: &mut Workbench| app.ui(ui), app);
    wait(&mut h, "the dataset", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    h
}

fn inside(rect: egui::Rect, size: egui::Vec2) -> bool {
    rect.min.x >= 0.0 && rect.min.y >= 0.0 && rect.max.x <= size.x && rect.max.y <= size.y
}

#[test]
fn every_toolbar_command_and_the_last_message_are_reachable_at_laptop_and_desktop_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    dataset(&root);
    for size in [
        egui::Vec2::new(1280.0, 720.0),
        egui::Vec2::new(1920.0, 1080.0),
    ] {
        let mut h = open_at(&root, size);
        for label in TOOLBAR {
            let on_screen = h
                .query_all_by_label(label)
                .any(|node| inside(node.rect(), size));
            assert!(on_screen, "{label} is off the window at {size:?}");
        }
        // The newest message, scrolled to where it is listed, is inside the window.
        let last = h.state().messages().last().unwrap().text.clone();
        h.get_by_label(&last).scroll_to_me();
        settle(&mut h);
        let rect = h.get_by_label(&last).rect();
        assert!(
            inside(rect, size),
            "{last:?} at {rect:?} is off the window at {size:?}"
        );
        drop(h);
    }
}

#[test]
fn the_help_window_scrolls_closes_with_esc_and_keeps_keys_and_clicks_from_the_app() {
    let dir = tempfile::tempdir().unwrap();
    let (_root, mut h) = open_generated(dir.path());
    let key = h.state().current_key().unwrap();
    h.key_press(egui::Key::F1);
    h.step();
    h.step();
    // Its last entry (panning) scrolls into view.
    let last = "Add to or remove from the selection";
    h.get_by_label(last).scroll_to_me();
    settle(&mut h);
    assert!(inside(
        h.get_by_label(last).rect(),
        egui::Vec2::new(1400.0, 900.0)
    ));
    assert!(
        h.query_by_label("Right drag, middle drag, Space + drag, or two-finger scroll")
            .is_some()
    );
    // Modal: N (next frame) and a click on the canvas do nothing behind it.
    h.key_press(egui::Key::N);
    h.step();
    assert_eq!(h.state().current_key().unwrap(), key);
    let pos = h.state().ui_from_image(Point::new(20.5, 20.5)).unwrap();
    for pressed in [true, false] {
        primary(&mut h, pos, pressed);
    }
    h.step();
    h.step();
    assert!(annotation(&h).plants.is_empty());
    // Closed by the click beside it, or by Esc: the keys reach the app again.
    if h.query_by_label(last).is_some() {
        h.key_press(egui::Key::Escape);
        h.step();
        h.step();
    }
    assert!(h.query_by_label(last).is_none(), "Esc closes the help");
    h.key_press(egui::Key::F1);
    h.step();
    h.step();
    assert!(h.query_by_label(last).is_some());
    h.key_press(egui::Key::Escape);
    h.step();
    h.step();
    assert!(h.query_by_label(last).is_none(), "Esc closes the help");
    h.key_press(egui::Key::N);
    h.step();
    assert_ne!(h.state().current_key().unwrap(), key);
}

/// At laptop sizes the help fits the window: its title, the single-key shortcuts of its key
/// column and Close are all inside (they were cut on both sides at 1280×720 and 1440×900).
#[test]
fn the_help_fits_the_window_at_laptop_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    dataset(&root);
    for size in [
        egui::Vec2::new(1280.0, 720.0),
        egui::Vec2::new(1440.0, 900.0),
        egui::Vec2::new(1024.0, 640.0),
    ] {
        let mut h = open_at(&root, size);
        h.key_press(egui::Key::F1);
        settle(&mut h);
        for label in ["Shortcuts", "Close"] {
            assert!(
                h.query_all_by_label(label)
                    .any(|node| inside(node.rect(), size)),
                "{label:?} is off the window at {size:?}"
            );
        }
        // The single-key shortcuts, each scrolled into view in the list (its left edge on the
        // window, not cut off beside it).
        for key in ["R", "E", "]", "[", "F1"] {
            h.query_all_by_label(key)
                .last()
                .unwrap_or_else(|| panic!("the key {key:?} is not listed"))
                .scroll_to_me();
            settle(&mut h);
            assert!(
                h.query_all_by_label(key)
                    .any(|node| inside(node.rect(), size)),
                "{key:?} scrolled off the window at {size:?}"
            );
        }
        drop(h);
    }
}

#[test]
fn right_drag_and_two_finger_scroll_pan_and_the_wheel_zooms_in_fine_steps() {
    let dir = tempfile::tempdir().unwrap();
    let (_root, mut h) = open_generated(dir.path());
    let p = Point::new(200.0, 150.0);
    let at = |h: &Harness<'_, Workbench>| h.state().ui_from_image(p).unwrap();
    let start = at(&h);
    // Right drag by (40, 25).
    h.event(Event::PointerMoved(start));
    h.step();
    h.event(Event::PointerButton {
        pos: start,
        button: PointerButton::Secondary,
        pressed: true,
        modifiers: Modifiers::NONE,
    });
    h.step();
    for i in 1..=5 {
        h.event(Event::PointerMoved(start + egui::vec2(8.0, 5.0) * i as f32));
        h.step();
    }
    h.event(Event::PointerButton {
        pos: start + egui::vec2(40.0, 25.0),
        button: PointerButton::Secondary,
        pressed: false,
        modifiers: Modifiers::NONE,
    });
    h.step();
    h.step();
    let moved = at(&h) - start;
    assert!((moved - egui::vec2(40.0, 25.0)).length() < 1.5, "{moved:?}");
    assert!(annotation(&h).plants.is_empty(), "a right drag is no click");
    // A trackpad's two-finger scroll pans by what it scrolled.
    let before = at(&h);
    h.event(Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: egui::vec2(-30.0, 12.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Trackpad,
        modifiers: Modifiers::NONE,
    });
    h.step();
    h.step();
    let moved = at(&h) - before;
    assert!(
        (moved - egui::vec2(-30.0, 12.0)).length() < 1.5,
        "{moved:?}"
    );
    // One notch of a mouse wheel zooms by about an eighth, about the cursor.
    let cursor = at(&h);
    h.event(Event::PointerMoved(cursor));
    h.step();
    let a = h.state().ui_from_image(Point::new(0.0, 0.0)).unwrap();
    h.event(Event::MouseWheel {
        unit: egui::MouseWheelUnit::Line,
        delta: egui::vec2(0.0, 1.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Wheel,
        modifiers: Modifiers::NONE,
    });
    h.step();
    h.step();
    let b = h.state().ui_from_image(Point::new(0.0, 0.0)).unwrap();
    let zoom = (b - cursor).length() / (a - cursor).length();
    assert!(zoom > 1.05 && zoom < 1.2, "one notch zoomed by {zoom}");
    assert!(
        (at(&h) - cursor).length() < 1.0,
        "the point under the cursor stays"
    );
    assert!(
        h.query_by_label_contains("right-drag or two-finger scroll pans")
            .is_some()
    );
}

#[test]
fn small_things_quit_key_symbols_plurals_and_the_view_settings_kept() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h) = open_generated(dir.path());
    // File → Quit, with its key.
    h.get_by_label("File").click();
    for _ in 0..4 {
        h.step();
    }
    assert!(h.query_by_label("Quit Ctrl+Q").is_some());
    h.key_press(egui::Key::Escape);
    for _ in 0..4 {
        h.step();
    }
    // The View menu writes "=" and "−", not key names.
    h.get_by_role_and_label(egui::accesskit::Role::Button, "View")
        .click();
    for _ in 0..4 {
        h.step();
    }
    assert!(h.query_by_label("Zoom in =").is_some());
    assert!(h.query_by_label("Zoom out −").is_some());
    assert!(h.query_by_label_contains("Equals").is_none());
    h.key_press(egui::Key::Escape);
    for _ in 0..4 {
        h.step();
    }
    // One plant, one frame: no "1 plants".
    click_image(&mut h, 30.5, 30.5);
    assert!(
        h.query_by_label("1 plant, 0 selected, 0 uncertain")
            .is_some()
    );
    // Messages start upper case.
    assert!(
        h.state()
            .messages()
            .iter()
            .all(|m| !m.text.starts_with(|c: char| c.is_lowercase())),
        "{:?}",
        h.state().messages()
    );
    // The view settings survive a restart through the settings file.
    h.get_by_label("NDVI").click();
    h.step();
    let settings = stemmark::gui::settings::ViewSettings::of(h.state());
    // Kept by a stable name, not the button's label.
    assert_eq!(settings.view, "ndvi");
    let path = dir.path().join("config/view.json");
    settings.save(&path).unwrap();
    drop(h);
    let mut app = Workbench::new(Source::Path(root)).unwrap();
    stemmark::gui::settings::ViewSettings::load(&path).apply_to(&mut app);
    assert_eq!(stemmark::gui::settings::ViewSettings::of(&app), settings);
    // A file written before, which kept the label, still gives its view.
    let old = stemmark::gui::settings::ViewSettings {
        view: "RGB/NIR blend".to_owned(),
        ..settings
    };
    old.apply_to(&mut app);
    assert_eq!(
        stemmark::gui::settings::ViewSettings::of(&app).view,
        "blend"
    );
}

#[test]
fn the_frame_list_follows_the_current_frame_and_draws_only_the_rows_in_view() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    let names: Vec<String> = (1..=300).map(|i| format!("f{i:03}")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    support::blank_dataset(&root, "long", &names, 64, 48);
    let mut h = harness(Workbench::new(Source::Path(root)).unwrap());
    h.step();
    if h.state().is_opening() {
        assert!(
            h.query_by_label_contains("No dataset open").is_none(),
            "\"No dataset open\" beside the opening progress"
        );
    }
    wait(&mut h, "the dataset", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    let size = egui::Vec2::new(1400.0, 900.0);
    let row = |h: &Harness<'_, Workbench>, n: usize| {
        h.query_by_label_contains(&format!("{n} f{n:03} · "))
            .map(|node| node.rect())
    };
    assert!(row(&h, 1).is_some_and(|r| inside(r, size)));
    assert!(row(&h, 300).is_none(), "rows far out of view are not drawn");
    // End: the list follows to frame 300.
    h.key_press(egui::Key::End);
    h.step();
    h.step();
    h.step();
    assert_eq!(h.state().current_key().unwrap().frame, "f300");
    let last = row(&h, 300);
    assert!(
        last.is_some_and(|r| inside(r, size)),
        "frame 300 at {last:?}"
    );
    assert!(row(&h, 1).is_none(), "frame 1 is out of view, not drawn");
}

/// Colour-blind-safe class colours: apart from each other and from leaves, also as someone with
/// deuteranopia or protanopia sees them (Viénot, Brettel and Mollon's 1999 projections); the
/// side panel has the size and palette settings.
#[test]
fn marker_colours_read_on_leaves_and_for_colour_blind_users() {
    use stemmark::gui::theme::class_color_in;
    type Rgb = [f32; 3];
    let seen = |c: Rgb, m: [[f32; 3]; 3]| -> Rgb {
        let lin = c.map(|v| (v / 255.0).powf(2.2));
        let out: Vec<f32> = m
            .iter()
            .map(|row| row[0] * lin[0] + row[1] * lin[1] + row[2] * lin[2])
            .collect();
        [out[0], out[1], out[2]].map(|v| v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0)
    };
    let normal = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let deuteranopia = [
        [0.29275, 0.70725, 0.0],
        [0.29275, 0.70725, 0.0],
        [-0.02234, 0.02234, 1.0],
    ];
    let protanopia = [
        [0.11238, 0.88762, 0.0],
        [0.11238, 0.88762, 0.0],
        [0.00401, -0.00401, 1.0],
    ];
    let distance = |a: Rgb, b: Rgb| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    // Leaves (the generated and real frames' vegetation) and soil, as RGB.
    let backgrounds: [Rgb; 2] = [[50.0, 120.0, 45.0], [71.0, 62.0, 50.0]];
    let classes: Vec<Rgb> = (0..3)
        .map(|i| {
            let c = class_color_in(None, i, true);
            [c.r(), c.g(), c.b()].map(f32::from)
        })
        .collect();
    for vision in [normal, deuteranopia, protanopia] {
        for (i, a) in classes.iter().enumerate() {
            for b in &classes[i + 1..] {
                let d = distance(seen(*a, vision), seen(*b, vision));
                assert!(d > 40.0, "classes {a:?} and {b:?} look alike ({d:.0})");
            }
            for bg in backgrounds {
                let d = distance(seen(*a, vision), seen(bg, vision));
                assert!(d > 60.0, "class {a:?} on {bg:?} ({d:.0})");
            }
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let (_root, h) = open_generated(dir.path());
    assert!(h.query_all_by_label("Marker size").next().is_some());
    assert!(h.query_by_label("Colour-blind-safe colours").is_some());
}

/// Digits typed into a field of a floating window (the map view's Min score, Match radius) go
/// into the field: no class shortcut fires, no frame is edited, no message appears.
#[test]
fn digits_typed_into_a_window_field_fire_no_shortcut() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut h) = open_generated(dir.path());
    let key = h.state().current_key().unwrap();
    let before = std::fs::read(root.join(format!(
        "sequences/{}/annotations/{}.json",
        key.sequence, key.frame
    )))
    .ok();
    h.state_mut().queue(stemmark::gui::Command::ToggleMaps);
    wait(&mut h, "the map view", |a| a.maps_window_rect().is_some());
    h.get_by_label_contains("Model's cut-off").click();
    h.step();
    h.step();
    let messages = h.state().messages().len();
    let class = h.state().current_class_name();
    // The map window's number boxes: the match radius slider's, then Min score.
    let window = h.state().maps_window_rect().unwrap();
    let boxes: Vec<egui::Rect> = h
        .query_all(egui_kittest::kittest::By::new().role(egui::accesskit::Role::SpinButton))
        .map(|n| n.rect())
        .filter(|r| window.contains_rect(*r))
        .collect();
    assert_eq!(boxes.len(), 2, "{boxes:?}");
    for rect in boxes {
        h.event(egui::Event::PointerButton {
            pos: rect.center(),
            button: egui::PointerButton::Primary,
            pressed: true,
            modifiers: egui::Modifiers::NONE,
        });
        h.event(egui::Event::PointerButton {
            pos: rect.center(),
            button: egui::PointerButton::Primary,
            pressed: false,
            modifiers: egui::Modifiers::NONE,
        });
        h.step();
        h.step();
        for digit in [egui::Key::Num5, egui::Key::Num2] {
            h.key_press(digit);
            h.event(egui::Event::Text(digit.symbol_or_name().to_owned()));
            h.step();
        }
        h.key_press(egui::Key::Enter);
        h.step();
    }
    assert_eq!(
        h.state().current_class_name(),
        class,
        "a class shortcut fired"
    );
    let new: Vec<_> = h.state().messages()[messages..]
        .iter()
        .map(|m| m.text.clone())
        .collect();
    assert!(new.is_empty(), "{new:?}");
    let after = std::fs::read(root.join(format!(
        "sequences/{}/annotations/{}.json",
        key.sequence, key.frame
    )))
    .ok();
    assert_eq!(before, after);
}

/// A frame with thousands of plants at once (a dense field, or an import of a whole survey):
/// at fit zoom the canvas draws them as dots of their class colour in one mesh rather than a
/// marker each (170,000 markers held gigabytes of vertices a frame), and zoomed in, where fewer
/// than the limit are on screen, as markers again.
#[test]
fn thousands_of_plants_on_screen_are_drawn_as_dots_until_zoomed_in() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    dataset(&root);
    let path = root.join("sequences/A-W4/annotations/000000.json");
    let mut ann: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let plants: Vec<serde_json::Value> = (0..6000u32)
        .map(|i| {
            let (x, y) = (
                f64::from(i % 100) * 4.8 + 2.0,
                f64::from(i / 100) * 5.3 + 2.0,
            );
            serde_json::json!({"id": i + 1, "class": "sugar_beet", "sep": [x, y]})
        })
        .collect();
    ann["plants"] = serde_json::Value::Array(plants);
    std::fs::write(&path, serde_json::to_vec(&ann).unwrap()).unwrap();

    let mut h = harness(Workbench::new(Source::Path(root)).unwrap());
    wait(&mut h, "the dataset", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    h.state_mut().go_to(0, 0);
    wait(&mut h, "the dense frame", |a| a.frame_on_screen());
    h.step();
    assert_eq!(h.state().plants_drawn_as_dots(), Some(6000));
    for _ in 0..4 {
        h.state_mut().queue(stemmark::gui::Command::ZoomIn);
        h.step();
    }
    h.step();
    assert_eq!(
        h.state().plants_drawn_as_dots(),
        None,
        "markers once zoomed in"
    );
}

/// Every text on screen has glyphs in the workbench's fonts: a character the fonts lack is drawn
/// as an empty box (the frame list's mark of the frames to annotate next once was). Walks the
/// accessibility tree of the main views: annotation, review mode with its gallery, the help.
#[test]
fn every_text_on_screen_has_glyphs_in_the_fonts() {
    use egui_kittest::kittest::NodeT;
    let dir = tempfile::tempdir().unwrap();
    let (_root, mut h) = open_generated(dir.path());
    let mut missing = BTreeMap::new();
    let mut check = |h: &mut Harness<'_, Workbench>, view: &str| {
        h.run();
        let texts: Vec<String> = h
            .root()
            .query_all(egui_kittest::kittest::By::new())
            .flat_map(|n| {
                let node = n.accesskit_node();
                [node.label(), node.value()]
            })
            .flatten()
            .collect();
        let font = egui::FontId::proportional(14.0);
        for text in texts {
            let lacking: String = text
                .chars()
                .filter(|&c| !c.is_whitespace() && !h.ctx.fonts_mut(|f| f.has_glyph(&font, c)))
                .collect();
            if !lacking.is_empty() {
                missing.insert(text, format!("{view}: {lacking:?}"));
            }
        }
    };
    check(&mut h, "annotation");
    h.state_mut().queue(stemmark::gui::Command::ToggleReview);
    h.run();
    h.state_mut().queue(stemmark::gui::Command::ToggleGallery);
    check(&mut h, "review");
    h.state_mut().queue(stemmark::gui::Command::ShowHelp);
    check(&mut h, "help");
    assert!(
        missing.is_empty(),
        "texts with characters the fonts lack: {missing:#?}"
    );

    // And every character of the workbench's string literals, shown or not in the views above.
    let font = egui::FontId::proportional(14.0);
    let mut lacking = BTreeMap::new();
    for (file, c) in literal_characters(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src/gui")) {
        if !h.ctx.fonts_mut(|f| f.has_glyph(&font, c)) {
            lacking.entry(c).or_insert(file);
        }
    }
    assert!(
        lacking.is_empty(),
        "characters the fonts lack, in: {lacking:#?}"
    );
}

/// The non-ASCII characters inside the string literals of the Rust files under `dir` (comment
/// lines left out), with a file each is in.
fn literal_characters(dir: &Path) -> Vec<(String, char)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(literal_characters(&path));
            continue;
        }
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text.lines().filter(|l| !l.trim_start().starts_with("//")) {
            let (mut inside, mut escaped) = (false, false);
            for c in line.chars() {
                match c {
                    '\\' if inside => escaped = !escaped,
                    '"' if !escaped => inside = !inside,
                    _ => {
                        if inside && !c.is_ascii() {
                            out.push((path.display().to_string(), c));
                        }
                        escaped = false;
                    }
                }
                if c != '\\' {
                    escaped = false;
                }
            }
        }
    }
    out
}
