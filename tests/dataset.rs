//! Opening, loading and saving datasets on disk: native round trips that keep unknown keys,
//! polygon SEPs re-derived, the plantcentroids layout, both spellings of sequence ids, images.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::path::{Path, PathBuf};

use image::{ImageBuffer, Luma, LumaA, Rgb, Rgba};
use serde_json::{Value, json};
use stemmark::dataset::{
    Channel, Dataset, DatasetError, FrameAnnotation, FrameStatus, ImageSize, Layout, Plant,
    Predictions, ScoredSep, load_frame_image, load_predictions, save_predictions, validate_dataset,
};
use stemmark::geometry::Point;

fn write_json(path: &Path, value: &Value) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, serde_json::to_string_pretty(value).unwrap()).unwrap();
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn rgb8(path: &Path, width: u32, height: u32) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    ImageBuffer::from_fn(width, height, |x, y| Rgb([x as u8, y as u8, 200u8]))
        .save(path)
        .unwrap();
}

fn gray8(path: &Path, width: u32, height: u32) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    ImageBuffer::from_fn(width, height, |x, y| Luma([(10 * x + y) as u8]))
        .save(path)
        .unwrap();
}

/// A native dataset with one sequence (folder `A_W4`, id `A-W4`) of frames 8×6 px, and unknown
/// keys at every level.
fn native_dataset(root: &Path, frames: &[&str]) -> PathBuf {
    write_json(
        &root.join("dataset.json"),
        &json!({
            "schema_version": 1,
            "name": "round trip",
            "classes": [
                {"name": "sugar_beet", "geometry": "point", "color": "#00ff00", "x_class": 1},
                {"name": "grass_weed", "geometry": "polygon", "x_class": {"deep": [1, 2]}}
            ],
            "gsd_mm_per_px": 0.3,
            "default_sigma_px": 17.0,
            "network_downsample": 2,
            "camera": {"height_m": 1.0, "fx_px": 3000.0, "fy_px": 3000.0,
                       "cx_px": 4.0, "cy_px": 3.0, "x_lens": "25mm"},
            "x_top": "kept"
        }),
    );
    let seq = root.join("sequences").join("A_W4");
    write_json(
        &seq.join("sequence.json"),
        &json!({"schema_version": 1, "id": "A-W4", "x_weather": {"sun": true}}),
    );
    for name in frames {
        rgb8(&seq.join("rgb").join(format!("{name}.png")), 8, 6);
        gray8(&seq.join("nir").join(format!("{name}.png")), 8, 6);
    }
    seq
}

#[test]
fn native_round_trip_keeps_unknown_keys_at_every_level() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let seq_dir = native_dataset(root, &["0001"]);
    let annotation_path = seq_dir.join("annotations").join("0001.json");
    let original = json!({
        "schema_version": 1,
        "image": {"width": 8, "height": 6},
        "status": "in_progress",
        "plants": [
            {"id": 1, "class": "sugar_beet", "sep": [2.5, 3.5], "x_plant": "kept",
             "note": "leaf damage"},
            {"id": 5, "class": "grass_weed", "sep": [0.0, 0.0],
             "polygon": [[1.0, 1.0], [5.0, 1.0], [5.0, 3.0], [1.0, 3.0]],
             "uncertain": true, "x_plant": [1, {"a": null}]}
        ],
        "x_frame": {"reviewer": "ck", "when": "2017-01-01"}
    });
    write_json(&annotation_path, &original);

    let dataset = Dataset::open(root).unwrap();
    assert_eq!(dataset.layout, Layout::Native);
    assert_eq!(dataset.meta.extra["x_top"], "kept");
    assert_eq!(dataset.meta.classes[0].extra["x_class"], 1);
    assert_eq!(
        dataset.meta.camera.as_ref().unwrap().extra["x_lens"],
        "25mm"
    );
    let seq = dataset.sequence("A-W4").unwrap();
    assert_eq!(seq.meta.extra["x_weather"], json!({"sun": true}));
    let frame = &seq.frames[0];
    let ann = dataset.load_annotation(seq, frame).unwrap();
    assert_eq!(ann.extra["x_frame"]["reviewer"], "ck");
    assert_eq!(ann.plants[1].extra["x_plant"], json!([1, {"a": null}]));

    dataset.save_annotation(seq, frame, &ann).unwrap();
    let saved = read_json(&annotation_path);
    let mut expected = original.clone();
    // The polygon plant's SEP is re-derived: the centroid of the rectangle.
    expected["plants"][1]["sep"] = json!([3.0, 2.0]);
    assert_eq!(saved, expected);

    // dataset.json and sequence.json survive a save too.
    stemmark::dataset::save_dataset_meta(root, &dataset.meta).unwrap();
    stemmark::dataset::save_sequence_meta(&seq.dir, &seq.meta).unwrap();
    let again = Dataset::open(root).unwrap();
    assert_eq!(again.meta, dataset.meta);
    assert_eq!(again.sequences, dataset.sequences);
    assert_eq!(
        read_json(&root.join("dataset.json"))["classes"][1]["x_class"]["deep"],
        json!([1, 2])
    );

    // No temporary files are left behind and the dataset is still valid.
    let leftovers: Vec<_> = std::fs::read_dir(seq.dir.join("annotations"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 1, "{leftovers:?}");
    let report = validate_dataset(root);
    assert!(report.is_ok(), "{report}");
}

#[test]
fn polygon_sep_is_rederived_on_load() {
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = native_dataset(dir.path(), &["0001"]);
    write_json(
        &seq_dir.join("annotations/0001.json"),
        &json!({
            "schema_version": 1, "image": {"width": 8, "height": 6}, "status": "done",
            "plants": [{"id": 1, "class": "grass_weed", "sep": [7.0, 5.0],
                        "polygon": [[0.0, 0.0], [6.0, 0.0], [0.0, 3.0]]}]
        }),
    );
    let dataset = Dataset::open(dir.path()).unwrap();
    let seq = &dataset.sequences[0];
    let ann = dataset.load_annotation(seq, &seq.frames[0]).unwrap();
    let sep = ann.plants[0].sep;
    assert!(
        (sep[0] - 2.0).abs() < 1e-12 && (sep[1] - 1.0).abs() < 1e-12,
        "{sep:?}"
    );
}

#[test]
fn missing_annotation_is_an_unlabelled_frame_of_the_image_size() {
    let dir = tempfile::tempdir().unwrap();
    native_dataset(dir.path(), &["0001"]);
    let dataset = Dataset::open(dir.path()).unwrap();
    let seq = &dataset.sequences[0];
    let ann = dataset.load_annotation(seq, &seq.frames[0]).unwrap();
    assert_eq!(ann.status, FrameStatus::Unlabelled);
    assert_eq!(
        ann.image,
        ImageSize {
            width: 8,
            height: 6
        }
    );
    assert!(ann.plants.is_empty());
}

#[test]
fn saving_an_invalid_annotation_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = native_dataset(dir.path(), &["0001"]);
    let dataset = Dataset::open(dir.path()).unwrap();
    let seq = &dataset.sequences[0];
    let frame = &seq.frames[0];
    let mut ann = FrameAnnotation::new(ImageSize {
        width: 8,
        height: 6,
    });
    ann.plants
        .push(Plant::point(1, "sugar_beet", Point::new(1.0, 1.0)));
    dataset.save_annotation(seq, frame, &ann).unwrap();
    let before = std::fs::read(&frame.annotation).unwrap();

    for bad in [
        Plant::point(2, "sugar_beet", Point::new(f64::NAN, 1.0)),
        Plant::point(2, "sugar_beet", Point::new(9.0, 1.0)),
        Plant::point(1, "sugar_beet", Point::new(2.0, 1.0)),
        Plant::point(2, "maize", Point::new(2.0, 1.0)),
    ] {
        let mut broken = ann.clone();
        broken.plants.push(bad);
        let error = dataset.save_annotation(seq, frame, &broken).unwrap_err();
        assert!(matches!(error, DatasetError::Invalid { .. }), "{error}");
        assert!(error.to_string().contains("0001.json"), "{error}");
    }
    let mut wrong_size = ann.clone();
    wrong_size.image.width = 9;
    assert!(dataset.save_annotation(seq, frame, &wrong_size).is_err());
    assert_eq!(std::fs::read(&frame.annotation).unwrap(), before);
    assert_eq!(
        std::fs::read_dir(seq_dir.join("annotations"))
            .unwrap()
            .count(),
        1
    );
}

#[test]
fn both_sequence_spellings_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    native_dataset(dir.path(), &["0001"]);
    let dataset = Dataset::open(dir.path()).unwrap();
    assert_eq!(dataset.sequence("A-W4").unwrap().id(), "A-W4");
    assert_eq!(dataset.sequence("A_W4").unwrap().id(), "A-W4");
    assert_eq!(dataset.sequence("A_W4").unwrap().weeks(), Some(4));
    assert!(dataset.sequence("B-W4").is_none());
    // The folder name is `A_W4` and the id `A-W4`: that is a match, not a problem.
    assert!(validate_dataset(dir.path()).is_ok());

    let pc = tempfile::tempdir().unwrap();
    plantcentroids_sequence(&pc.path().join("B_W5"), &["0001"], None);
    let dataset = Dataset::open(pc.path()).unwrap();
    let seq = dataset.sequence("B-W5").unwrap();
    assert_eq!(seq.id(), "B-W5");
    assert_eq!(seq.meta.weeks_after_germination, Some(5));
    assert!(std::ptr::eq(seq, dataset.sequence("B_W5").unwrap()));
}

#[test]
fn frames_are_in_natural_order() {
    let dir = tempfile::tempdir().unwrap();
    native_dataset(dir.path(), &["frame10", "frame2", "frame1"]);
    let dataset = Dataset::open(dir.path()).unwrap();
    let names: Vec<&str> = dataset.sequences[0]
        .frames
        .iter()
        .map(|f| f.name.as_str())
        .collect();
    assert_eq!(names, ["frame1", "frame2", "frame10"]);
    // `dataset.json` itself may be given.
    let again = Dataset::open(&dir.path().join("dataset.json")).unwrap();
    assert_eq!(again.frame_count(), 3);
}

/// A plantcentroids sequence folder with 8×6 px frames; `label` writes the label images.
fn plantcentroids_sequence(dir: &Path, frames: &[&str], label: Option<&dyn Fn(&Path)>) {
    for name in frames {
        rgb8(
            &dir.join("rgb_undistorted").join(format!("{name}.png")),
            8,
            6,
        );
        gray8(&dir.join("nir").join(format!("{name}.png")), 8, 6);
        if let Some(label) = label {
            let path = dir.join("label_sparse").join(format!("{name}.png"));
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            label(&path);
        }
    }
}

fn seps(ann: &FrameAnnotation) -> Vec<[f64; 2]> {
    ann.plants.iter().map(|p| p.sep).collect()
}

#[test]
fn plantcentroids_labels_are_seps_at_pixel_centres() {
    let dir = tempfile::tempdir().unwrap();
    let label8 = |path: &Path| {
        let mut img = ImageBuffer::<Luma<u8>, Vec<u8>>::new(8, 6);
        img.put_pixel(3, 1, Luma([255]));
        img.put_pixel(0, 5, Luma([1]));
        img.save(path).unwrap();
    };
    let label16 = |path: &Path| {
        let mut img = ImageBuffer::<Luma<u16>, Vec<u16>>::new(8, 6);
        img.put_pixel(7, 0, Luma([1]));
        img.put_pixel(2, 4, Luma([60000]));
        img.save(path).unwrap();
    };
    plantcentroids_sequence(&dir.path().join("A_W4"), &["0001"], Some(&label8));
    plantcentroids_sequence(&dir.path().join("C_W8"), &["0001"], Some(&label16));
    let dataset = Dataset::open(dir.path()).unwrap();
    assert_eq!(dataset.layout, Layout::PlantCentroids);
    assert!(dataset.is_read_only());
    assert_eq!(dataset.meta.default_sigma_px, 17.0);
    assert_eq!(dataset.meta.network_downsample, 2);
    assert_eq!(dataset.meta.gsd_mm_per_px, None);
    assert_eq!(
        dataset.meta.name,
        dir.path().file_name().unwrap().to_string_lossy()
    );

    let a = dataset.sequence("A-W4").unwrap();
    let ann = dataset.load_annotation(a, &a.frames[0]).unwrap();
    assert_eq!(seps(&ann), [[3.5, 1.5], [0.5, 5.5]]);
    assert_eq!(ann.status, FrameStatus::Done);
    assert!(
        ann.plants
            .iter()
            .all(|p| p.class == "sugar_beet" && !p.uncertain)
    );
    assert_eq!(
        ann.image,
        ImageSize {
            width: 8,
            height: 6
        }
    );

    let c = dataset.sequence("C_W8").unwrap();
    let ann = dataset.load_annotation(c, &c.frames[0]).unwrap();
    assert_eq!(seps(&ann), [[7.5, 0.5], [2.5, 4.5]]);
    let ids: Vec<u64> = ann.plants.iter().map(|p| p.id).collect();
    assert_eq!(ids, [1, 2]);

    // Read-only: saving is refused and writes nothing.
    let error = dataset.save_annotation(c, &c.frames[0], &ann).unwrap_err();
    assert!(matches!(error, DatasetError::ReadOnly { .. }), "{error}");
    assert!(error.to_string().contains("read-only"), "{error}");
    assert!(validate_dataset(dir.path()).is_ok());
}

#[test]
fn plantcentroids_single_sequence_root_and_numbered_names() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("D_W6");
    rgb8(&seq.join("rgb_undistorted/rgb_0007.png"), 8, 6);
    gray8(&seq.join("nir/nir_0007.png"), 8, 6);
    let mut label = ImageBuffer::<Luma<u8>, Vec<u8>>::new(8, 6);
    label.put_pixel(1, 2, Luma([9]));
    std::fs::create_dir_all(seq.join("label_sparse")).unwrap();
    label.save(seq.join("label_sparse/label_0007.png")).unwrap();

    let dataset = Dataset::open(&seq).unwrap();
    assert_eq!(dataset.sequences.len(), 1);
    let s = &dataset.sequences[0];
    assert_eq!(s.id(), "D-W6");
    let frame = &s.frames[0];
    assert_eq!(frame.name, "rgb_0007");
    assert!(frame.nir.ends_with("nir/nir_0007.png"));
    assert!(frame.annotation.ends_with("label_sparse/label_0007.png"));
    let ann = dataset.load_annotation(s, frame).unwrap();
    assert_eq!(seps(&ann), [[1.5, 2.5]]);
    let image = load_frame_image(frame).unwrap();
    assert_eq!((image.width, image.height, image.bit_depth), (8, 6, 8));
}

#[test]
fn frame_images_8_and_16_bit() {
    let dir = tempfile::tempdir().unwrap();
    native_dataset(dir.path(), &["a", "b", "c"]);
    let seq_dir = dir.path().join("sequences/A_W4");
    // b: 16-bit RGBA and a 16-bit gray NIR. c: 8-bit RGB and a 3-channel 16-bit NIR.
    ImageBuffer::from_fn(8, 6, |x, y| {
        Rgba([x as u16 * 1000, y as u16 * 1000, 65535u16, 7u16])
    })
    .save(seq_dir.join("rgb/b.png"))
    .unwrap();
    ImageBuffer::from_fn(8, 6, |x, _| LumaA([x as u16 * 300, 0u16]))
        .save(seq_dir.join("nir/b.png"))
        .unwrap();
    ImageBuffer::from_fn(8, 6, |x, y| Rgb([x as u16 + 100, y as u16, 1u16]))
        .save(seq_dir.join("nir/c.png"))
        .unwrap();
    let dataset = Dataset::open(dir.path()).unwrap();
    let frames = &dataset.sequences[0].frames;

    let a = load_frame_image(&frames[0]).unwrap();
    assert_eq!(
        (a.width, a.height, a.bit_depth, a.max_value()),
        (8, 6, 8, 255)
    );
    assert_eq!(a.rgb.len(), 3 * 8 * 6);
    assert_eq!(a.nir.len(), 8 * 6);
    // Pixel (row 2, col 3): RGB (3, 2, 200), NIR 10 * 3 + 2.
    let k = 2 * 8 + 3;
    assert_eq!(&a.rgb[3 * k..3 * k + 3], [3, 2, 200]);
    assert_eq!(a.nir[k], 32);
    let blue = a.channel_f32(Channel::Blue);
    assert!(blue.iter().all(|&v| (v - 200.0 / 255.0).abs() < 1e-7));
    assert_eq!(a.channel_f32(Channel::Nir)[k], 32.0 / 255.0);

    let b = load_frame_image(&frames[1]).unwrap();
    assert_eq!(b.bit_depth, 16);
    assert_eq!(&b.rgb[3 * k..3 * k + 3], [3000, 2000, 65535]);
    assert_eq!(b.nir[k], 900);
    assert_eq!(b.channel_f32(Channel::Blue)[0], 1.0);

    // Mixed depths: the 8-bit RGB is widened exactly to 16 bits.
    let c = load_frame_image(&frames[2]).unwrap();
    assert_eq!(c.bit_depth, 16);
    assert_eq!(&c.rgb[3 * k..3 * k + 3], [3 * 257, 2 * 257, 200 * 257]);
    assert_eq!(c.nir[k], 103);
    assert_eq!(c.channel_f32(Channel::Red)[k], 3.0 / 255.0);
    // The pixel readout gives each file's own units: the RGB file's 3, the NIR file's 103.
    assert_eq!(c.source_depth, [8, 16]);
    assert_eq!(c.in_file_units(0, c.rgb[3 * k]), 3);
    assert_eq!(c.in_file_units(1, c.nir[k]), 103);
    assert_eq!(b.in_file_units(0, b.rgb[3 * k]), 3000);
}

#[test]
fn predictions_round_trip_and_refusals() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("predictions/A-W4/0001.json");
    let mut predictions = Predictions {
        schema_version: 1,
        sequence: "A-W4".into(),
        frame: "0001".into(),
        downsample: 2.0,
        source: None,
        seps: vec![ScoredSep {
            x: 1.25,
            y: 2.5,
            score: 0.9,
        }],
        extra: Default::default(),
    };
    predictions
        .extra
        .insert("x_model".into(), json!({"epoch": 3}));
    save_predictions(&path, &predictions).unwrap();
    assert_eq!(load_predictions(&path).unwrap(), predictions);

    let mut bad = predictions.clone();
    bad.seps[0].score = f64::INFINITY;
    let error = save_predictions(&path, &bad).unwrap_err();
    assert!(error.to_string().contains("/seps/0/score"), "{error}");
    assert_eq!(load_predictions(&path).unwrap(), predictions);

    std::fs::write(
        &path,
        r#"{"schema_version": 1, "sequence": "A-W4", "frame": "0001",
        "downsample": 0, "seps": []}"#,
    )
    .unwrap();
    let error = load_predictions(&path).unwrap_err();
    assert!(error.to_string().contains("/downsample"), "{error}");
}

#[test]
fn validation_lists_every_problem() {
    let dir = tempfile::tempdir().unwrap();
    let seq_dir = native_dataset(dir.path(), &["0001", "0002"]);
    write_json(
        &seq_dir.join("annotations/0001.json"),
        &json!({"schema_version": 1, "image": {"width": 8, "height": 6}, "plants": [
            {"id": 1, "class": "sugar_beet", "sep": [20.0, 1.0]},
            {"id": 1, "class": "weed", "sep": [1.0, 1.0]}]}),
    );
    write_json(
        &seq_dir.join("annotations/0002.json"),
        &json!({"schema_version": 1, "image": {"width": 8, "height": "six"}}),
    );
    write_json(
        &seq_dir.join("annotations/0003.json"),
        &json!({"schema_version": 1, "image": {"width": 8, "height": 6}}),
    );
    std::fs::remove_file(seq_dir.join("nir/0002.png")).unwrap();
    std::fs::write(seq_dir.join("rgb/0004.bmp"), b"not read").unwrap();
    let report = validate_dataset(dir.path());
    let text = report.to_string();
    for expected in [
        "0001.json: /plants/0/sep: plant 1: the SEP (20, 1) is outside the 8×6 image",
        "0001.json: /plants/1/id: duplicate plant id 1",
        "0001.json: /plants/1/class: plant 1: unknown class \"weed\"",
        "0002.json: /image/height: \"six\" is not of type \"integer\" (type)",
        "nir/0002.png: NIR image is missing",
        "0003.json: annotation without an RGB image",
        "0004.bmp: only PNG, TIFF and JPEG images are read",
    ] {
        assert!(text.contains(expected), "missing {expected:?} in\n{text}");
    }
    assert_eq!(report.problems.len(), 7, "{text}");
    assert_eq!((report.sequences, report.frames), (1, 2));
}

#[test]
fn a_dataset_written_with_the_save_functions_opens_and_validates() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("new");
    let meta = stemmark::dataset::DatasetMeta::new("written");
    stemmark::dataset::save_dataset_meta(&root, &meta).unwrap();
    let seq_dir = root.join("sequences/B-W6");
    let mut seq = stemmark::dataset::SequenceMeta {
        schema_version: 1,
        id: "B-W6".into(),
        weeks_after_germination: Some(6),
        date: Some("2016-06-01".into()),
        field: None,
        notes: None,
        extra: Default::default(),
    };
    stemmark::dataset::save_sequence_meta(&seq_dir, &seq).unwrap();
    rgb8(&seq_dir.join("rgb/0001.png"), 8, 6);
    gray8(&seq_dir.join("nir/0001.png"), 8, 6);
    let size = ImageSize {
        width: 8,
        height: 6,
    };
    let mut ann = FrameAnnotation::new(size);
    ann.plants
        .push(Plant::point(1, "sugar_beet", Point::new(4.0, 3.0)));
    let path = seq_dir.join("annotations/0001.json");
    stemmark::dataset::save_annotation_file(&path, &ann, Some(&meta), Some(size)).unwrap();

    let dataset = Dataset::open(&root).unwrap();
    let s = dataset.sequence("B_W6").unwrap();
    assert_eq!(dataset.load_annotation(s, &s.frames[0]).unwrap(), ann);
    assert!(validate_dataset(&root).is_ok());

    // Invalid descriptions are refused before anything is written.
    seq.schema_version = 2;
    assert!(stemmark::dataset::save_sequence_meta(&seq_dir, &seq).is_err());
    let mut bad_meta = meta.clone();
    bad_meta.default_sigma_px = f64::NAN;
    assert!(stemmark::dataset::save_dataset_meta(&root, &bad_meta).is_err());
    assert_eq!(Dataset::open(&root).unwrap(), dataset);
}
