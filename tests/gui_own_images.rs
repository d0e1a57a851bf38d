//! Your own field images through the workbench (egui_kittest on the real app): File → New
//! dataset…, File → Add sequence… with its pairing shown before anything is written, and the
//! Import dialog's strict and repair options with the list of the shapes left out.

#![cfg(feature = "gui")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use stemmark::annotate::FrameKey;
use stemmark::dataset::{Dataset, FrameAnnotation};
use stemmark::gui::{JobKey, Source, Workbench};

mod support;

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

/// Opens a File menu entry as a user would.
fn file_menu(h: &mut Harness<'_, Workbench>, entry: &str) {
    h.get_by_label("File").click();
    for _ in 0..4 {
        h.step();
    }
    // The menu's button, not a message that names the entry.
    h.get_by(|n| n.role() == Role::Button && n.label().is_some_and(|l| l.contains(entry)))
        .click();
    // The command runs after the frame; the dialog is laid out in the frame after that.
    for _ in 0..4 {
        h.step();
    }
}

/// Types `text` into the field labelled `label`.
fn type_into(h: &mut Harness<'_, Workbench>, label: &str, text: &str) {
    h.get_by_label(label).focus();
    h.step();
    h.get_by_label(label).type_text(text);
    h.step();
}

/// Whether some widget shows `text` (a label and its text run both match).
fn shown(h: &Harness<'_, Workbench>, text: &str) -> bool {
    h.query_all_by_label_contains(text).next().is_some()
}

fn messages(h: &Harness<'_, Workbench>) -> Vec<String> {
    h.state()
        .messages()
        .iter()
        .map(|m| m.text.clone())
        .collect()
}

/// A camera's two folders: `IMG_000n_rgb.png` and `IMG_000n_nir.png` of 64×48 px for frames 1
/// and 2, and an RGB image of frame 3 without its NIR partner.
fn camera_folders(dir: &Path) -> (PathBuf, PathBuf) {
    let (rgb, nir) = (dir.join("cam/RGB"), dir.join("cam/NIR"));
    std::fs::create_dir_all(&rgb).unwrap();
    std::fs::create_dir_all(&nir).unwrap();
    for n in 1..=3u8 {
        let colour = image::RgbImage::from_fn(64, 48, |x, y| image::Rgb([x as u8 * 4, y as u8, n]));
        colour
            .save(rgb.join(format!("IMG_000{n}_rgb.png")))
            .unwrap();
        if n < 3 {
            let grey = image::GrayImage::from_fn(64, 48, |x, _| image::Luma([x as u8 * 3 + n]));
            grey.save(nir.join(format!("IMG_000{n}_nir.png"))).unwrap();
        }
    }
    (rgb, nir)
}

#[test]
fn a_new_dataset_and_a_sequence_from_two_folders_through_the_dialogs() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb, nir) = camera_folders(dir.path());
    let root = dir.path().join("field");

    // Started on a folder that holds no dataset: nothing is open, New dataset… still works.
    let missing = dir.path().join("no-dataset-here");
    let mut h = harness(Workbench::new(Source::Path(missing)).unwrap());
    wait(&mut h, "the failed opening", |a| !a.is_opening());
    assert!(h.state().document().is_none());
    file_menu(&mut h, "New dataset…");
    assert!(h.state().new_dataset_dialog().open);
    h.state_mut().new_dataset_dialog_mut().folder = root.display().to_string();
    h.step();
    type_into(&mut h, "Name", "my field");
    type_into(&mut h, "Ground sampling distance (mm per pixel)", "0.3");
    h.get_by_label("Create").click();
    h.step();
    wait(&mut h, "the new dataset to open", |a| {
        !a.is_running(JobKey::NewDataset) && !a.is_opening()
    });
    assert!(h.state().document().is_some(), "{:?}", messages(&h));
    assert!(!h.state().new_dataset_dialog().open);
    // The canvas says what the new, empty dataset needs, not "No dataset open".
    assert!(
        h.state()
            .canvas_placeholder()
            .starts_with("This dataset has no frames yet"),
        "{}",
        h.state().canvas_placeholder()
    );
    let dataset = Dataset::open(&root).unwrap();
    assert_eq!(dataset.meta.name, "my field");
    assert_eq!(dataset.meta.gsd_mm_per_px, Some(0.3));
    assert_eq!(dataset.meta.classes.len(), 3);
    assert!(dataset.sequences.is_empty());

    // A second dataset into the same folder is refused, with a message that says why.
    let before = std::fs::read(root.join("dataset.json")).unwrap();
    file_menu(&mut h, "New dataset…");
    h.get_by_label("Create").click();
    h.step();
    wait(&mut h, "the refusal", |a| !a.is_running(JobKey::NewDataset));
    let outcome = h.state().new_dataset_dialog().outcome.clone().unwrap().1;
    assert!(outcome.contains("exists already"), "{outcome}");
    assert!(outcome.contains("dataset.json"), "{outcome}");
    assert_eq!(std::fs::read(root.join("dataset.json")).unwrap(), before);
    h.state_mut().new_dataset_dialog_mut().open = false;
    h.step();

    // Add sequence…: the pairing is shown first, and nothing is written until Add.
    file_menu(&mut h, "Add sequence…");
    assert!(h.state().add_sequence_dialog().open);
    type_into(&mut h, "Sequence id", "A-W4");
    {
        let d = h.state_mut().add_sequence_dialog_mut();
        d.rgb = rgb.display().to_string();
        d.nir = nir.display().to_string();
    }
    h.step();
    h.get_by_label("Preview").click();
    h.step();
    wait(&mut h, "the pairing", |a| {
        !a.is_running(JobKey::AddSequence)
    });
    let plan = h.state().add_sequence_dialog().current_plan().cloned();
    let plan = plan.unwrap_or_else(|| panic!("{:?}", messages(&h)));
    assert_eq!(plan.frames.len(), 2);
    assert_eq!(plan.rgb_only, vec![rgb.join("IMG_0003_rgb.png")]);
    assert!(shown(&h, "2 pairs"));
    assert!(shown(&h, "64×48 (2)"));
    assert!(shown(&h, "IMG_0003_rgb.png"), "the leftover is listed");
    assert!(!root.join("sequences").exists(), "a preview writes nothing");

    h.get_by_label("Add").click();
    h.step();
    wait(&mut h, "the sequence to be written", |a| {
        !a.is_running(JobKey::AddSequence)
    });
    let seq = root.join("sequences/A-W4");
    for file in ["rgb/IMG_0001.png", "nir/IMG_0001.png", "rgb/IMG_0002.png"] {
        assert!(seq.join(file).is_file(), "{file}: {:?}", messages(&h));
    }
    assert!(!seq.join("rgb/IMG_0003.png").exists());
    let sequence_json = std::fs::read_to_string(seq.join("sequence.json")).unwrap();
    assert!(
        sequence_json.contains("IMG_0001_rgb.png"),
        "{sequence_json}"
    );
    let dataset = Dataset::open(&root).unwrap();
    assert_eq!(dataset.sequence("A-W4").unwrap().frames.len(), 2);

    // The workbench shows the new sequence's first frame.
    assert_eq!(
        h.state().current_key(),
        Some(FrameKey::new("A-W4", "IMG_0001"))
    );
    wait(
        &mut h,
        "the first frame on screen",
        Workbench::frame_on_screen,
    );
    assert!(!h.state().add_sequence_dialog().open);
    assert!(
        messages(&h)
            .iter()
            .any(|m| m.contains("Added sequence A-W4 with 2 frames")),
        "{:?}",
        messages(&h)
    );
}

/// A LabelMe file for frame `0001` (64×48): a point, then a polygon whose edges 0 and 2 cross.
fn labelme_with_a_bow_tie(dir: &Path) -> PathBuf {
    let input = dir.join("labelme/A-W4");
    std::fs::create_dir_all(&input).unwrap();
    let file = serde_json::json!({
        "version": "5.4.1", "flags": {}, "imagePath": "0001.png",
        "imageWidth": 64, "imageHeight": 48, "imageData": null,
        "shapes": [
            {"label": "sugar_beet", "shape_type": "point", "points": [[10.5, 12.5]],
             "group_id": null, "flags": {}},
            {"label": "grass_weed", "shape_type": "polygon",
             "points": [[20, 10], [50, 40], [50, 10], [20, 30]],
             "group_id": null, "flags": {}}
        ]
    });
    std::fs::write(input.join("0001.json"), file.to_string()).unwrap();
    input
}

fn annotation(h: &Harness<'_, Workbench>) -> FrameAnnotation {
    h.state().current_annotation().unwrap().clone()
}

/// After a click on "Import now": the job runs until its outcome is in the dialog.
fn import_now(h: &mut Harness<'_, Workbench>) -> String {
    h.get_by_label("Import now").click();
    h.step();
    wait(h, "the import", |a| !a.is_running(JobKey::Interchange));
    h.state().interchange().outcome.clone().unwrap().1
}

/// Waits until autosave has written `plants` plants into `file`.
fn wait_on_disk(h: &mut Harness<'_, Workbench>, file: &Path, plants: usize) {
    let start = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(file)
            && let Ok(ann) = serde_json::from_str::<FrameAnnotation>(&text)
            && ann.plants.len() == plants
        {
            return;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "not on disk");
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_strict_import_refuses_and_otherwise_the_left_out_shape_is_listed() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("data");
    support::blank_dataset(&root, "imports", &["0001"], 64, 48);
    let input = labelme_with_a_bow_tie(dir.path());
    let annotation_file = root.join("sequences/A-W4/annotations/0001.json");
    let mut h = harness(Workbench::new(Source::Path(root.clone())).unwrap());
    wait(&mut h, "the dataset", |a| {
        !a.is_opening() && a.frame_on_screen()
    });

    file_menu(&mut h, "Import…");
    assert!(h.state().interchange().strict, "strict is the default");
    h.state_mut().interchange_mut().path = input.display().to_string();
    h.step();

    // Strict: the whole import is refused, naming the file and the reason; nothing is written.
    let outcome = import_now(&mut h);
    assert!(outcome.contains("intersects itself"), "{outcome}");
    assert!(outcome.contains("0001.json"), "{outcome}");
    assert!(annotation(&h).plants.is_empty());
    assert!(h.state().interchange().left_out.is_empty());
    for _ in 0..10 {
        h.step();
    }
    assert!(!annotation_file.exists(), "a refused import writes nothing");

    // Not strict: the point is imported, the polygon left out and listed in the dialog.
    h.get_by_label("Strict (refuse the whole import if any shape is left out)")
        .click();
    h.step();
    let outcome = import_now(&mut h);
    assert!(outcome.contains("1 shape or file left out"), "{outcome}");
    let ann = annotation(&h);
    assert_eq!(ann.plants.len(), 1, "{outcome}");
    assert_eq!(ann.plants[0].class, "sugar_beet");
    let left_out = h.state().interchange().left_out.clone();
    assert_eq!(left_out.len(), 1, "{left_out:?}");
    assert_eq!(left_out[0].shape, Some(1));
    assert_eq!(left_out[0].label, "grass_weed");
    assert_eq!(left_out[0].source, input.join("0001.json"));
    assert!(shown(&h, "Left out (1)"));
    assert!(
        shown(&h, "intersects itself"),
        "the reason is shown in the dialog"
    );
    wait_on_disk(&mut h, &annotation_file, 1);

    // Repaired: the polygon comes in as its largest simple loop, and the dialog says so.
    h.get_by_label("Replace existing annotations").click();
    h.get_by_label("Repair self-intersecting polygons").click();
    h.step();
    let outcome = import_now(&mut h);
    assert_eq!(annotation(&h).plants.len(), 2, "{outcome}");
    assert!(h.state().interchange().left_out.is_empty());
    assert!(shown(&h, "Changed on the way in (1)"));
    assert!(shown(&h, "largest simple loop"));
    wait_on_disk(&mut h, &annotation_file, 2);
}

/// A frame wider than the GPU's largest texture (egui's `max_texture_side`: 2048 in this
/// harness, 16384 on most desktop GPUs, where an 18000 × 1200 px frame made egui_glow panic):
/// it opens, drawn from a texture shrunk to fit, while the frame keeps its own pixels.
#[test]
fn a_frame_wider_than_the_largest_texture_opens() {
    let dir = tempfile::tempdir().unwrap();
    let (rgb, nir) = (dir.path().join("cam/rgb"), dir.path().join("cam/nir"));
    std::fs::create_dir_all(&rgb).unwrap();
    std::fs::create_dir_all(&nir).unwrap();
    let (w, h) = (5000u32, 240u32);
    image::RgbImage::from_fn(w, h, |x, _| image::Rgb([(x % 256) as u8, 90, 30]))
        .save(rgb.join("strip.png"))
        .unwrap();
    image::GrayImage::from_fn(w, h, |x, _| image::Luma([(x / 20 % 256) as u8]))
        .save(nir.join("strip.png"))
        .unwrap();
    let ds = dir.path().join("ds");
    let bin = env!("CARGO_BIN_EXE_stemmark");
    let run = |args: &[&std::ffi::OsStr]| {
        let out = std::process::Command::new(bin).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run(&["new".as_ref(), ds.as_os_str()]);
    run(&[
        "add-sequence".as_ref(),
        ds.as_os_str(),
        "--id".as_ref(),
        "A-W4".as_ref(),
        "--rgb".as_ref(),
        rgb.as_os_str(),
        "--nir".as_ref(),
        nir.as_os_str(),
    ]);
    let mut harness = harness(Workbench::new(Source::Path(ds)).unwrap());
    wait(&mut harness, "the wide frame on screen", |a| {
        !a.is_opening() && a.frame_on_screen()
    });
    let max = harness.ctx.input(|i| i.max_texture_side);
    let [tw, th] = harness.state().frame_texture_size().unwrap();
    assert!(tw <= max && th <= max, "{tw}×{th} over {max}");
    assert_eq!(
        tw,
        5000 / 3,
        "shrunk by the smallest whole factor that fits"
    );
    let image = harness.state().image_on_screen().unwrap();
    assert_eq!((image.width, image.height), (w, h));
    for _ in 0..3 {
        harness.step();
    }
}
