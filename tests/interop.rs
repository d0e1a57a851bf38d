//! Round trips through LabelMe, COCO and CVAT 1.1 (points, polygons, uncertain plants, notes),
//! and refusals that write nothing.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

mod support;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use support::snapshot;

use image::{ImageBuffer, Luma, Rgb};
use stemmark::dataset::{
    Dataset, DatasetMeta, FrameAnnotation, FrameStatus, ImageSize, Plant, SequenceMeta,
    save_annotation_file, save_dataset_meta, save_sequence_meta,
};
use stemmark::geometry::Point;
use stemmark::interop::coco::CocoOrigin;
use stemmark::interop::{
    InteropError, InteropFormat, export_dataset, import_into, read_annotations,
};

const W: u32 = 64;
const H: u32 = 48;

fn annotation(seed: f64, status: FrameStatus) -> FrameAnnotation {
    let mut ann = FrameAnnotation::new(ImageSize {
        width: W,
        height: H,
    });
    ann.status = status;
    let mut a = Plant::point(
        3,
        "sugar_beet",
        Point::new(10.123_456_789_012 + seed, 20.987_654_321),
    );
    a.note = Some("leaf <tip> & \"stem\"".to_owned());
    let mut b = Plant::point(7, "dicot_weed", Point::new(0.1 / 3.0, 47.999_999_9));
    b.uncertain = true;
    let mut c = Plant::point(8, "grass_weed", Point::default());
    c.polygon = Some(vec![
        [30.1, 10.2 + seed],
        [40.7, 11.3],
        [38.25, 20.125],
        [31.0 / 3.0 + 20.0, 19.0],
    ]);
    c.uncertain = true;
    let mut d = Plant::point(9, "grass_weed", Point::default());
    d.polygon = Some(vec![[50.0, 30.0], [60.5, 31.0], [55.0, 40.0]]);
    ann.plants = vec![a, b, c, d];
    ann
}

/// A dataset of two sequences with two frames each; `annotated` writes the annotation files.
fn dataset(root: &Path, annotated: bool) -> Dataset {
    let meta = DatasetMeta::new("interop");
    save_dataset_meta(root, &meta).unwrap();
    for (s, id) in ["A-W4", "B-W5"].iter().enumerate() {
        let dir = root.join("sequences").join(id);
        save_sequence_meta(
            &dir,
            &SequenceMeta {
                schema_version: 1,
                id: (*id).to_owned(),
                weeks_after_germination: None,
                date: None,
                field: None,
                notes: None,
                extra: Default::default(),
            },
        )
        .unwrap();
        for (f, name) in ["0001", "0002"].iter().enumerate() {
            for sub in ["rgb", "nir"] {
                std::fs::create_dir_all(dir.join(sub)).unwrap();
            }
            ImageBuffer::from_fn(W, H, |x, y| Rgb([x as u8, y as u8, 9u8]))
                .save(dir.join("rgb").join(format!("{name}.png")))
                .unwrap();
            ImageBuffer::from_fn(W, H, |x, _| Luma([x as u8]))
                .save(dir.join("nir").join(format!("{name}.png")))
                .unwrap();
            if annotated {
                let status = [
                    FrameStatus::Done,
                    FrameStatus::Reviewed,
                    FrameStatus::InProgress,
                ][(s + f) % 3];
                let ann = annotation((s * 2 + f) as f64 * 0.37, status);
                save_annotation_file(
                    &dir.join("annotations").join(format!("{name}.json")),
                    &ann,
                    Some(&meta),
                    Some(ann.image),
                )
                .unwrap();
            }
        }
    }
    Dataset::open(root).unwrap()
}

fn all_annotations(ds: &Dataset) -> Vec<FrameAnnotation> {
    ds.sequences
        .iter()
        .flat_map(|s| {
            s.frames
                .iter()
                .map(move |f| ds.load_annotation(s, f).unwrap())
        })
        .collect()
}

fn assert_same(a: &FrameAnnotation, b: &FrameAnnotation, keep_status: bool) {
    assert_eq!(a.image, b.image);
    if keep_status {
        assert_eq!(a.status, b.status);
    }
    assert_eq!(a.plants.len(), b.plants.len());
    for (p, q) in a.plants.iter().zip(&b.plants) {
        assert_eq!(p.id, q.id);
        assert_eq!(p.class, q.class);
        assert_eq!(p.uncertain, q.uncertain);
        assert_eq!(p.note, q.note);
        assert!(
            p.sep_point().distance(q.sep_point()) < 1e-6,
            "{:?} vs {:?}",
            p.sep,
            q.sep
        );
        match (&p.polygon, &q.polygon) {
            (Some(x), Some(y)) => {
                assert_eq!(x.len(), y.len());
                for (u, v) in x.iter().zip(y) {
                    assert!((u[0] - v[0]).abs() < 1e-6 && (u[1] - v[1]).abs() < 1e-6);
                }
            }
            (None, None) => {}
            _ => panic!("polygon lost for plant {}", p.id),
        }
    }
}

fn round_trip(format: InteropFormat, keep_status: bool) {
    let dir = tempfile::tempdir().unwrap();
    let source = dataset(&dir.path().join("src"), true);
    let out = dir.path().join("out");
    let files = export_dataset(&source, format, &out, CocoOrigin::Centre).unwrap();
    assert!(!files.is_empty());
    let target = dataset(&dir.path().join("dst"), false);
    let read = read_annotations(format, &out, None, &target.meta).unwrap();
    let summary = import_into(&target, &read, false, &out).unwrap();
    assert_eq!(summary.frames, 4);
    assert_eq!(summary.plants, 16);
    let target = Dataset::open(&dir.path().join("dst")).unwrap();
    let (a, b) = (all_annotations(&source), all_annotations(&target));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_same(x, y, keep_status);
    }
    // A second import is refused unless asked to overwrite, and changes nothing.
    let before = std::fs::read(target.sequences[0].frames[0].annotation.clone()).unwrap();
    let err = import_into(&target, &read, false, &out).unwrap_err();
    assert!(
        matches!(err, InteropError::WouldOverwrite { count: 4, .. }),
        "{err}"
    );
    assert_eq!(
        std::fs::read(&target.sequences[0].frames[0].annotation).unwrap(),
        before
    );
    import_into(&target, &read, true, &out).unwrap();
}

#[test]
fn labelme_round_trip() {
    round_trip(InteropFormat::Labelme, true);
}

#[test]
fn coco_round_trip() {
    round_trip(InteropFormat::Coco, true);
}

#[test]
fn cvat_round_trip() {
    // CVAT has no frame status.
    round_trip(InteropFormat::Cvat, false);
}

#[test]
fn coco_keypoints_are_pixel_indices() {
    let dir = tempfile::tempdir().unwrap();
    let source = dataset(&dir.path().join("src"), true);
    let out = dir.path().join("out");
    export_dataset(&source, InteropFormat::Coco, &out, CocoOrigin::Centre).unwrap();
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("A-W4.json")).unwrap()).unwrap();
    let first = &doc["annotations"][0];
    let k = first["keypoints"].as_array().unwrap();
    assert!((k[0].as_f64().unwrap() - (10.123_456_789_012 - 0.5)).abs() < 1e-12);
    assert_eq!(k[2], 2);
    assert_eq!(doc["categories"][0]["keypoints"][0], "sep");
    let poly = &doc["annotations"][2];
    assert_eq!(poly["segmentation"][0].as_array().unwrap().len(), 8);
    assert_eq!(poly["attributes"]["uncertain"], true);
}

/// For the route COCO → datumaro → CVAT (datumaro passes keypoints on as they are, CVAT reads
/// them as continuous coordinates), `--coco-origin corner` writes the SEPs themselves, and the
/// file says so; either file imports back onto the SEPs, its origin read from `info`.
#[test]
fn coco_keypoints_at_the_corner_origin_for_datumaro_and_cvat() {
    let dir = tempfile::tempdir().unwrap();
    let source = dataset(&dir.path().join("src"), true);
    for (origin, name, shift) in [
        (CocoOrigin::Corner, "corner", 0.0),
        (CocoOrigin::Centre, "centre", 0.5),
    ] {
        let out = dir.path().join(name);
        export_dataset(&source, InteropFormat::Coco, &out, origin).unwrap();
        let file = out.join("A-W4.json");
        let doc: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
        assert_eq!(doc["info"]["stemmark_keypoint_origin"], name);
        let k = doc["annotations"][0]["keypoints"].as_array().unwrap();
        assert!((k[0].as_f64().unwrap() - (10.123_456_789_012 - shift)).abs() < 1e-12);
        // Read back with the default origin (auto): the SEPs as they were.
        let back = read_annotations(InteropFormat::Coco, &file, None, &source.meta).unwrap();
        let seq = source.sequence("A-W4").unwrap();
        for entry in &back[0].frames {
            let frame = seq.frame(&entry.frame).unwrap();
            let want = source.load_annotation(seq, frame).unwrap();
            for (got, want) in entry.annotation.plants.iter().zip(&want.plants) {
                let d = (got.sep[0] - want.sep[0]).hypot(got.sep[1] - want.sep[1]);
                assert!(d < 1e-9, "{name}: {:?} against {:?}", got.sep, want.sep);
            }
        }
    }
}

#[test]
fn unsupported_labelme_shape_is_refused_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let target = dataset(&dir.path().join("dst"), false);
    let input = dir.path().join("labelme").join("A-W4");
    std::fs::create_dir_all(&input).unwrap();
    let good = serde_json::json!({
        "version": "5.4.1", "flags": {}, "imagePath": "0001.png", "imageData": null,
        "imageWidth": W, "imageHeight": H,
        "shapes": [{"label": "sugar_beet", "points": [[3.5, 4.5]], "shape_type": "point", "flags": {}}]
    });
    let mut bad = good.clone();
    bad["imagePath"] = "0002.png".into();
    bad["shapes"] = serde_json::json!([
        {"label": "sugar_beet", "points": [[1.0, 2.0], [5.0, 6.0]], "shape_type": "rectangle", "flags": {}}
    ]);
    std::fs::write(input.join("0001.json"), good.to_string()).unwrap();
    std::fs::write(input.join("0002.json"), bad.to_string()).unwrap();
    let err = read_annotations(InteropFormat::Labelme, &input, None, &target.meta).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, InteropError::UnsupportedShape { .. }),
        "{msg}"
    );
    assert!(
        msg.contains("rectangle") && msg.contains("0002.json"),
        "{msg}"
    );
    assert!(!target.sequences[0].frames[0].annotation.exists());

    // Foreign files without status flags import as done.
    std::fs::remove_file(input.join("0002.json")).unwrap();
    let read = read_annotations(InteropFormat::Labelme, &input, None, &target.meta).unwrap();
    import_into(&target, &read, false, &input).unwrap();
    let seq = &target.sequences[0];
    let ann = target.load_annotation(seq, &seq.frames[0]).unwrap();
    assert_eq!(ann.status, FrameStatus::Done);
    assert_eq!(ann.plants[0].sep, [3.5, 4.5]);

    // Two files for one frame: refused, naming the frame; nothing is replaced.
    std::fs::write(input.join("copy.json"), good.to_string()).unwrap();
    let before = std::fs::read(&seq.frames[0].annotation).unwrap();
    let read = read_annotations(InteropFormat::Labelme, &input, None, &target.meta).unwrap();
    let msg = import_into(&target, &read, true, &input)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("A-W4/0001") && msg.contains("twice"), "{msg}");
    assert_eq!(std::fs::read(&seq.frames[0].annotation).unwrap(), before);
}

#[test]
fn unknown_class_and_cvat_box_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let target = dataset(&dir.path().join("dst"), false);
    let xml = dir.path().join("A-W4.xml");
    std::fs::write(
        &xml,
        r#"<?xml version="1.0"?><annotations><version>1.1</version>
        <image id="0" name="0001.png" width="64" height="48">
          <box label="sugar_beet" xtl="1" ytl="2" xbr="3" ybr="4"></box>
        </image></annotations>"#,
    )
    .unwrap();
    let err = read_annotations(InteropFormat::Cvat, &xml, None, &target.meta).unwrap_err();
    assert!(err.to_string().contains("\"box\""), "{err}");
    std::fs::write(
        &xml,
        r#"<annotations><image id="0" name="0001.png" width="64" height="48">
          <points label="maize" points="1,2"></points></image></annotations>"#,
    )
    .unwrap();
    let err = read_annotations(InteropFormat::Cvat, &xml, None, &target.meta).unwrap_err();
    assert!(err.to_string().contains("maize"), "{err}");
}

/// A case of `tests/bad/export/`: its folder, its format (from the name's prefix), its one input
/// file and the lines of its `expect.txt`.
#[derive(Debug)]
struct BadImport {
    case: PathBuf,
    format: InteropFormat,
    input: PathBuf,
    expect: Vec<String>,
}

fn bad_import_cases() -> Vec<BadImport> {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/export");
    let mut cases: Vec<PathBuf> = std::fs::read_dir(&corpus)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    cases.sort();
    cases
        .into_iter()
        .map(|case| {
            let name = case.file_name().unwrap().to_string_lossy().into_owned();
            let format = match name.split('_').next().unwrap() {
                "labelme" => InteropFormat::Labelme,
                "coco" => InteropFormat::Coco,
                "cvat" => InteropFormat::Cvat,
                other => panic!("{name}: no format {other:?} (name cases <format>_<what>)"),
            };
            let inputs: Vec<PathBuf> = snapshot(&case)
                .into_keys()
                .filter(|p| p.file_name().unwrap() != "expect.txt")
                .collect();
            assert_eq!(
                inputs.len(),
                1,
                "{name}: one input file per case: {inputs:?}"
            );
            let expect: Vec<String> = std::fs::read_to_string(case.join("expect.txt"))
                .unwrap()
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with('#'))
                .map(str::to_owned)
                .collect();
            assert!(!expect.is_empty(), "{name}: empty expect.txt");
            BadImport {
                input: inputs[0].clone(),
                case,
                format,
                expect,
            }
        })
        .collect()
}

#[test]
fn bad_inputs_corpus_gives_clear_errors_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let target = dataset(&dir.path().join("dst"), false);
    let cases = bad_import_cases();
    let before = snapshot(&target.root);
    let mut per_format: HashMap<String, usize> = HashMap::new();
    for BadImport {
        case,
        format,
        input,
        expect,
    } in &cases
    {
        let name = case.file_name().unwrap().to_string_lossy();
        let corpus_before = snapshot(case);
        // Read and import in one go, as `convert --from` and the import dialog do.
        let err = read_annotations(*format, case, None, &target.meta)
            .and_then(|read| import_into(&target, &read, true, case))
            .unwrap_err();
        let msg = err.to_string().replace('\\', "/");
        for e in expect {
            assert!(msg.contains(e.as_str()), "{name}: {e:?} not in: {msg}");
        }
        // The message names the broken file itself (not only its folder, not our annotation).
        let file = input.strip_prefix(case.parent().unwrap()).unwrap();
        let file = file.to_string_lossy().replace('\\', "/");
        assert!(msg.contains(&file), "{name}: {file} not named in: {msg}");
        assert_eq!(
            snapshot(&target.root),
            before,
            "{name}: the dataset changed"
        );
        assert_eq!(snapshot(case), corpus_before, "{name}: the input changed");
        *per_format
            .entry(name.split('_').next().unwrap().to_owned())
            .or_default() += 1;
    }
    assert_eq!(cases.len(), 22, "{cases:?}");
    for format in ["labelme", "coco", "cvat"] {
        assert!(
            per_format.get(format).copied().unwrap_or(0) >= 5,
            "{per_format:?}"
        );
    }
}

/// Text replacements, `(from, to)`.
type Edits<'a> = &'a [(&'a str, &'a str)];

#[test]
fn the_good_twins_of_the_bad_imports_are_accepted() {
    // The corpus files are the shapes those tools write: mended, they import.
    let dir = tempfile::tempdir().unwrap();
    let target = dataset(&dir.path().join("dst"), false);
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/export");
    let size = [("1296", "64"), ("966", "48")];
    let cases: [(&str, InteropFormat, Edits, usize); 5] = [
        ("labelme_size_mismatch", InteropFormat::Labelme, &size, 2),
        ("coco_size_mismatch", InteropFormat::Coco, &size, 1),
        ("cvat_size_mismatch", InteropFormat::Cvat, &size, 1),
        (
            "cvat_nan_points",
            InteropFormat::Cvat,
            &[("nan,", "10.5,")],
            1,
        ),
        (
            "coco_missing_category_id",
            InteropFormat::Coco,
            &[("\"category_id\": 9", "\"category_id\": 1")],
            1,
        ),
    ];
    for (case, format, edits, plants) in cases {
        let src = corpus.join(case);
        let copy = dir.path().join(case);
        for (path, bytes) in snapshot(&src) {
            if path.file_name().unwrap() == "expect.txt" {
                continue;
            }
            let mut text = String::from_utf8(bytes).unwrap();
            for (from, to) in edits {
                assert!(text.contains(from), "{case}: no {from:?}");
                text = text.replace(from, to);
            }
            let out = copy.join(path.strip_prefix(&src).unwrap());
            std::fs::create_dir_all(out.parent().unwrap()).unwrap();
            std::fs::write(out, text).unwrap();
        }
        let read = read_annotations(format, &copy, None, &target.meta).unwrap();
        let summary = import_into(&target, &read, true, &copy).unwrap();
        assert_eq!(summary.plants, plants, "{case}");
    }
}
