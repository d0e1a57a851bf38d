//! Imports and exports on files shaped like those LabelMe 5, labelme2coco, datumaro (CVAT's COCO
//! export) and CVAT write, for the bugs such files showed.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::path::Path;

use stemmark::dataset::{Dataset, FrameAnnotation, FrameStatus, ImageSize, Plant};
use stemmark::geometry::Point;
use stemmark::interop::coco::CocoOrigin;
use stemmark::interop::{
    ImportOptions, InteropFormat, export_dataset, import_with, read_annotations_with,
};

mod support;

fn target(root: &Path) -> Dataset {
    support::blank_dataset(root, "real files", &["0001", "0002"], 64, 48)
}

fn lenient() -> ImportOptions {
    ImportOptions::default()
}

/// A COCO file as datumaro writes it (CVAT's "COCO Keypoints 1.0" export): `occluded`
/// attributes, `segmentation: []` on points, keypoints on the corner origin.
fn datumaro_coco(images: &str, annotations: &str) -> String {
    format!(
        r#"{{"licenses": [{{"name": "", "id": 0, "url": ""}}],
  "info": {{"contributor": "", "date_created": "", "description": "", "url": "", "version": "", "year": ""}},
  "categories": [
    {{"id": 1, "name": "sugar_beet", "supercategory": "", "keypoints": ["sep"], "skeleton": []}},
    {{"id": 2, "name": "person", "supercategory": "", "keypoints": ["nose","left_eye","right_eye","left_ear","right_ear","left_shoulder","right_shoulder","left_elbow","right_elbow","left_wrist","right_wrist","left_hip","right_hip","left_knee","right_knee","left_ankle","right_ankle"], "skeleton": []}},
    {{"id": 3, "name": "grass_weed", "supercategory": "", "keypoints": [], "skeleton": []}}],
  "images": [{images}],
  "annotations": [{annotations}]}}"#
    )
}

const TWO_IMAGES: &str = r#"{"id": 1, "width": 64, "height": 48, "file_name": "0001.png", "license": 0, "flickr_url": "", "coco_url": "", "date_captured": 0},
    {"id": 2, "width": 64, "height": 48, "file_name": "0002.png", "license": 0, "flickr_url": "", "coco_url": "", "date_captured": 0}"#;

#[test]
fn datumaro_coco_keypoints_multi_rings_and_unlabelled_points() {
    let dir = tempfile::tempdir().unwrap();
    let ds = target(&dir.path().join("ds"));
    let file = dir.path().join("A-W4.json");
    let annotations = r#"
    {"id": 1, "image_id": 1, "category_id": 1, "segmentation": [], "area": 0.0, "bbox": [10.0, 12.0, 0.0, 0.0], "iscrowd": 0, "attributes": {"occluded": false}, "keypoints": [10.0, 12.0, 2], "num_keypoints": 1},
    {"id": 2, "image_id": 1, "category_id": 1, "segmentation": [], "area": 0.0, "bbox": [0, 0, 0, 0], "iscrowd": 0, "attributes": {"occluded": false}, "keypoints": [0, 0, 0], "num_keypoints": 0},
    {"id": 3, "image_id": 1, "category_id": 1, "segmentation": [], "area": 0.0, "bbox": [64, 48, 0, 0], "iscrowd": 0, "attributes": {"occluded": false}, "keypoints": [64.0, 48.0, 2], "num_keypoints": 1},
    {"id": 4, "image_id": 2, "category_id": 2, "segmentation": [], "area": 0.0, "bbox": [0, 0, 1, 1], "iscrowd": 0, "attributes": {"occluded": false}, "keypoints": [1,1,2,2,2,2,3,3,2,4,4,2,5,5,2,6,6,2,7,7,2,8,8,2,9,9,2,10,10,2,11,11,2,12,12,2,13,13,2,14,14,2,15,15,2,16,16,2,17,17,2], "num_keypoints": 17},
    {"id": 5, "image_id": 2, "category_id": 3, "segmentation": [[1, 1, 3, 1, 3, 3, 1, 3], [20, 20, 40, 20, 40, 40, 20, 40]], "area": 404.0, "bbox": [1, 1, 39, 39], "iscrowd": 0, "attributes": {"occluded": false}},
    {"id": 6, "image_id": 2, "category_id": 3, "segmentation": [], "area": 0.0, "bbox": [1, 1, 0, 0], "iscrowd": 0, "attributes": {"occluded": false}, "keypoints": [1, 1, 2]}"#;
    std::fs::write(&file, datumaro_coco(TWO_IMAGES, annotations)).unwrap();
    let report = import_with(&ds, InteropFormat::Coco, &file, None, false, &lenient()).unwrap();
    let seq = &ds.sequences[0];
    let one = ds.load_annotation(seq, &seq.frames[0]).unwrap();
    // Corner origin (datumaro): (10, 12) stays (10, 12); the border point stays on the border.
    let seps: Vec<[f64; 2]> = one.plants.iter().map(|p| p.sep).collect();
    assert_eq!(seps, [[10.0, 12.0], [64.0, 48.0]]);
    let two = ds.load_annotation(seq, &seq.frames[1]).unwrap();
    // The larger ring of the two, its centroid (30, 30).
    assert_eq!(two.plants.len(), 1);
    assert_eq!(two.plants[0].sep, [30.0, 30.0]);
    let reasons: Vec<String> = report.left_out.iter().map(ToString::to_string).collect();
    assert_eq!(reasons.len(), 3, "{reasons:?}");
    assert!(
        reasons[0].contains("shape 1") && reasons[0].contains("visibility 0"),
        "{reasons:?}"
    );
    assert!(
        reasons[1].contains("shape 3") && reasons[1].contains("17 keypoints"),
        "{reasons:?}"
    );
    assert!(
        reasons[2].contains("shape 5") && reasons[2].contains("segmentation is empty"),
        "{reasons:?}"
    );
    assert!(
        reasons.iter().all(|r| r.contains("A-W4.json")),
        "{reasons:?}"
    );
    assert!(
        report.notes[0].reason.contains("2 rings"),
        "{:?}",
        report.notes
    );
    assert_eq!(report.exit_code(), 1);

    // Told the centre origin, the same keypoint is (10.5, 12.5).
    let centre = ImportOptions {
        coco_origin: CocoOrigin::Centre,
        ..lenient()
    };
    let read = read_annotations_with(InteropFormat::Coco, &file, None, &ds.meta, &centre).unwrap();
    assert_eq!(
        read.sequences[0].frames[0].annotation.plants[0].sep,
        [10.5, 12.5]
    );
}

#[test]
fn coco_duplicate_ids_and_empty_segmentations_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let ds = target(&dir.path().join("ds"));
    let file = dir.path().join("A-W4.json");
    let images = r#"{"id": 7, "width": 64, "height": 48, "file_name": "0001.png"},
        {"id": 7, "width": 64, "height": 48, "file_name": "0002.png"}"#;
    std::fs::write(&file, datumaro_coco(images, "")).unwrap();
    let strict = ImportOptions {
        strict: true,
        ..lenient()
    };
    let err = read_annotations_with(InteropFormat::Coco, &file, None, &ds.meta, &strict)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("duplicate image ids: 7 (0001.png and 0002.png)") && err.contains("A-W4.json"),
        "{err}"
    );
    let text = datumaro_coco(TWO_IMAGES, "").replace("\"id\": 3, \"name\"", "\"id\": 1, \"name\"");
    std::fs::write(&file, text).unwrap();
    let err = read_annotations_with(InteropFormat::Coco, &file, None, &ds.meta, &strict)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("duplicate category ids: 1 (sugar_beet and grass_weed)"),
        "{err}"
    );
    let annotations = r#"{"id": 1, "image_id": 1, "category_id": 3, "segmentation": {"counts": "abc", "size": [48, 64]}, "area": 1.0, "bbox": [0,0,1,1], "iscrowd": 1}"#;
    std::fs::write(&file, datumaro_coco(TWO_IMAGES, annotations)).unwrap();
    let read =
        read_annotations_with(InteropFormat::Coco, &file, None, &ds.meta, &lenient()).unwrap();
    assert!(
        read.left_out[0].reason.contains("RLE"),
        "{:?}",
        read.left_out
    );
}

#[test]
fn exports_keep_status_area_and_an_image_path_labelme_can_open() {
    let dir = tempfile::tempdir().unwrap();
    let ds = target(&dir.path().join("ds"));
    let seq = &ds.sequences[0];
    let mut ann = FrameAnnotation::new(ImageSize {
        width: 64,
        height: 48,
    });
    ann.status = FrameStatus::InProgress;
    ann.plants = vec![Plant::point(1, "sugar_beet", Point::new(5.0, 6.0))];
    ds.save_annotation(seq, &seq.frames[0], &ann).unwrap();

    let out = dir.path().join("labelme");
    export_dataset(&ds, InteropFormat::Labelme, &out, CocoOrigin::Centre).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("A-W4/0001.json")).unwrap())
            .unwrap();
    let image_path = json["imagePath"].as_str().unwrap();
    assert!(image_path.starts_with("../"), "{image_path}");
    let resolved = out.join("A-W4").join(image_path);
    assert_eq!(
        std::fs::canonicalize(resolved).unwrap(),
        std::fs::canonicalize(&seq.frames[0].rgb).unwrap()
    );
    // Read back, the path's file name still finds the frame.
    let other = target(&dir.path().join("other"));
    let report = import_with(
        &other,
        InteropFormat::Labelme,
        &out,
        None,
        false,
        &lenient(),
    )
    .unwrap();
    assert_eq!((report.summary.frames, report.exit_code()), (2, 0));

    let out = dir.path().join("cvat");
    export_dataset(&ds, InteropFormat::Cvat, &out, CocoOrigin::Centre).unwrap();
    let other = target(&dir.path().join("cvat-back"));
    import_with(&other, InteropFormat::Cvat, &out, None, false, &lenient()).unwrap();
    let seq = &other.sequences[0];
    let statuses: Vec<FrameStatus> = seq
        .frames
        .iter()
        .map(|f| other.load_annotation(seq, f).unwrap().status)
        .collect();
    assert_eq!(statuses, [FrameStatus::InProgress, FrameStatus::Unlabelled]);

    let out = dir.path().join("coco");
    export_dataset(&ds, InteropFormat::Coco, &out, CocoOrigin::Centre).unwrap();
    let coco: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("A-W4.json")).unwrap()).unwrap();
    // (2σ)² with σ = 17 px at half resolution: 68 px at full resolution.
    assert_eq!(coco["annotations"][0]["area"], 68.0 * 68.0);
}

#[test]
fn a_cvat_video_file_is_refused_with_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let ds = target(&dir.path().join("ds"));
    let file = dir.path().join("A-W4.xml");
    std::fs::write(
        &file,
        r#"<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <meta><task><name>A-W4</name><mode>interpolation</mode></task></meta>
  <track id="0" label="sugar_beet" source="manual">
    <points frame="0" keyframe="1" outside="0" occluded="0" points="10.00,12.00" z_order="0"></points>
    <points frame="1" keyframe="1" outside="1" occluded="0" points="10.00,12.00" z_order="0"></points>
  </track>
</annotations>"#,
    )
    .unwrap();
    let report = import_with(&ds, InteropFormat::Cvat, &file, None, false, &lenient()).unwrap();
    assert_eq!(report.exit_code(), 2);
    let reason = report.left_out[0].to_string();
    assert!(
        reason.contains("CVAT for video")
            && reason.contains("CVAT for images 1.1")
            && reason.contains("A-W4.xml"),
        "{reason}"
    );
}

/// A point CVAT marks occluded (hidden in the image), in CVAT for images 1.1 and in datumaro's
/// COCO, comes in uncertain, as the evaluation ignores it; a visible one stays certain.
#[test]
fn occluded_points_come_in_uncertain() {
    let dir = tempfile::tempdir().unwrap();
    let ds = target(&dir.path().join("ds"));
    let file = dir.path().join("A-W4.xml");
    std::fs::write(
        &file,
        r#"<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <image id="0" name="0001.png" width="64" height="48">
    <points label="sugar_beet" source="manual" occluded="1" points="10.00,12.00" z_order="0"></points>
    <points label="sugar_beet" source="manual" occluded="0" points="30.00,20.00" z_order="0"></points>
  </image>
</annotations>"#,
    )
    .unwrap();
    let read =
        read_annotations_with(InteropFormat::Cvat, &file, None, &ds.meta, &lenient()).unwrap();
    let plants = &read.sequences[0].frames[0].annotation.plants;
    let flags: Vec<bool> = plants.iter().map(|p| p.uncertain).collect();
    assert_eq!(flags, [true, false]);

    let coco = dir.path().join("coco.json");
    let annotations = r#"{"id": 1, "image_id": 1, "category_id": 1, "segmentation": [], "area": 0.0, "bbox": [10.0, 12.0, 0.0, 0.0], "iscrowd": 0, "attributes": {"occluded": true}, "keypoints": [10.0, 12.0, 2], "num_keypoints": 1},
    {"id": 2, "image_id": 1, "category_id": 1, "segmentation": [], "area": 0.0, "bbox": [30.0, 20.0, 0.0, 0.0], "iscrowd": 0, "attributes": {"occluded": false}, "keypoints": [30.0, 20.0, 2], "num_keypoints": 1}"#;
    std::fs::write(&coco, datumaro_coco(TWO_IMAGES, annotations)).unwrap();
    let read =
        read_annotations_with(InteropFormat::Coco, &coco, None, &ds.meta, &lenient()).unwrap();
    let flags: Vec<bool> = read.sequences[0].frames[0]
        .annotation
        .plants
        .iter()
        .map(|p| p.uncertain)
        .collect();
    assert_eq!(flags, [true, false]);
}
