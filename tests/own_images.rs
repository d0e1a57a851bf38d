//! A user's own camera folders through the real binary: `stemmark new`, `stemmark add-sequence`
//! from three cameras' layouts, a LabelMe import with shapes that cannot be imported, and the
//! bad-input corpus of `tests/bad/add_sequence/`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

mod support;
use std::path::{Path, PathBuf};
use support::snapshot;

use assert_cmd::Command;
use image::{ImageBuffer, Luma, Rgb, Rgba};
use stemmark::dataset::{Dataset, FrameStatus, load_frame_image};

fn stemmark() -> Command {
    Command::cargo_bin("stemmark").unwrap()
}

fn run(args: &[&str]) -> (i32, String, String) {
    let mut cmd = stemmark();
    for a in args {
        cmd.arg(a);
    }
    let out = cmd.output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `stemmark add-sequence DS --id ID --rgb RGB --nir NIR`.
fn add_pair(ds: &Path, id: &str, rgb: &Path, nir: &Path) -> (i32, String, String) {
    run(&[
        "add-sequence",
        s(ds),
        "--id",
        id,
        "--rgb",
        s(rgb),
        "--nir",
        s(nir),
    ])
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Camera 1: separate folders of 8-bit PNG pairs with equal names, 40×30 px.
fn camera_png_pairs(dir: &Path) -> (PathBuf, PathBuf) {
    let (rgb, nir) = (dir.join("rgb"), dir.join("nir"));
    std::fs::create_dir_all(&rgb).unwrap();
    std::fs::create_dir_all(&nir).unwrap();
    for k in [1u8, 2, 10] {
        ImageBuffer::from_fn(40, 30, |x, y| Rgb([x as u8, y as u8, k]))
            .save(rgb.join(format!("frame{k}.png")))
            .unwrap();
        ImageBuffer::from_fn(40, 30, |x, _| Luma([x as u8 + k]))
            .save(nir.join(format!("frame{k}.png")))
            .unwrap();
    }
    // A NIR image without its RGB partner: listed, not added.
    ImageBuffer::from_fn(40, 30, |_, _| Luma([1u8]))
        .save(nir.join("frame11.png"))
        .unwrap();
    (rgb, nir)
}

/// Camera 2: 16-bit TIFF pairs named IMG_0001_rgb.tif / IMG_0001_nir.tif, 50×20 px.
fn camera_tiff_suffixes(dir: &Path) -> (PathBuf, PathBuf) {
    let (rgb, nir) = (dir.join("RGB"), dir.join("NIR"));
    std::fs::create_dir_all(&rgb).unwrap();
    std::fs::create_dir_all(&nir).unwrap();
    for k in 1u16..=2 {
        ImageBuffer::from_fn(50, 20, |x, y| Rgb([x as u16 * 1000, y as u16 * 3000, k]))
            .save(rgb.join(format!("IMG_000{k}_rgb.tif")))
            .unwrap();
        ImageBuffer::from_fn(50, 20, |x, _| Luma([60_000 - x as u16 * k]))
            .save(nir.join(format!("IMG_000{k}_nir.tif")))
            .unwrap();
    }
    (rgb, nir)
}

/// Camera 3: one 4-channel 16-bit RGBN PNG per frame, 33×17 px.
fn camera_rgbn(dir: &Path) -> PathBuf {
    let rgbn = dir.join("rgbn");
    std::fs::create_dir_all(&rgbn).unwrap();
    for k in 1u16..=2 {
        ImageBuffer::from_fn(33, 17, |x, y| {
            Rgba([x as u16, y as u16, k, 40_000 + x as u16])
        })
        .save(rgbn.join(format!("shot-{k}.png")))
        .unwrap();
    }
    rgbn
}

#[test]
fn new_writes_a_valid_dataset_and_refuses_an_existing_one() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("field");
    let (code, out, err) = run(&[
        "new",
        s(&ds),
        "--classes",
        "sugar_beet:point,crop:point,grass_weed:polygon",
        "--camera-height-m",
        "0.9",
        "--fx",
        "3000",
        "--cx",
        "648",
        "--cy",
        "483",
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let dataset = Dataset::open(&ds).unwrap();
    assert_eq!(dataset.meta.name, "field");
    let names: Vec<&str> = dataset
        .meta
        .classes
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    assert_eq!(names, ["sugar_beet", "crop", "grass_weed"]);
    assert_eq!(dataset.meta.default_sigma_px, 17.0);
    assert_eq!(dataset.meta.network_downsample, 2);
    // 0.9 m over a 3000 px focal length: 0.3 mm per pixel.
    assert!((dataset.meta.gsd_mm_per_px.unwrap() - 0.3).abs() < 1e-12);
    assert_eq!(dataset.meta.camera.as_ref().unwrap().fy_px, 3000.0);
    let (code, _, _) = run(&["validate", s(&ds)]);
    assert_eq!(code, 0);

    let before = snapshot(&ds);
    let (code, _, err) = run(&["new", s(&ds)]);
    assert_eq!(code, 2);
    assert!(
        err.contains("a dataset exists already") && err.contains("dataset.json"),
        "{err}"
    );
    assert_eq!(snapshot(&ds), before);
    let (code, _, err) = run(&["new", s(&tmp.path().join("x")), "--classes", "a:box"]);
    assert_eq!(code, 2);
    assert!(err.contains("\"box\""), "{err}");
    assert!(!tmp.path().join("x").exists());
}

#[test]
fn three_cameras_make_one_dataset_and_a_labelme_import_lists_what_it_left_out() {
    let tmp = tempfile::tempdir().unwrap();
    let cams = tmp.path().join("cams");
    let ds = tmp.path().join("ds");
    let (code, _, err) = run(&["new", s(&ds), "--gsd-mm", "0.3"]);
    assert_eq!(code, 0, "{err}");

    let (rgb, nir) = camera_png_pairs(&cams.join("one"));
    let (code, out, err) = add_pair(&ds, "A-W4", &rgb, &nir);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("3 frame(s) for sequence A-W4: 40×30 (3)"),
        "{out}"
    );
    assert!(
        out.contains("NIR image without an RGB image") && out.contains("frame11.png"),
        "{out}"
    );

    let (rgb, nir) = camera_tiff_suffixes(&cams.join("two"));
    let (code, out, err) = run(&[
        "add-sequence",
        s(&ds),
        "--id",
        "B_W5",
        "--rgb",
        s(&rgb),
        "--nir",
        s(&nir),
        "--date",
        "2016-05-12",
        "--copy",
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("copied"), "{out}");

    let rgbn = camera_rgbn(&cams.join("three"));
    let (code, out, err) = run(&["add-sequence", s(&ds), "--id", "C-W6", "--rgbn", s(&rgbn)]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("split into RGB and NIR PNGs"), "{out}");

    let (code, out, err) = run(&["validate", s(&ds)]);
    assert_eq!(code, 0, "{out}{err}");
    let dataset = Dataset::open(&ds).unwrap();
    let frames = |id: &str| -> Vec<String> {
        dataset
            .sequence(id)
            .unwrap()
            .frames
            .iter()
            .map(|f| f.name.clone())
            .collect()
    };
    assert_eq!(frames("A-W4"), ["frame1", "frame2", "frame10"]);
    assert_eq!(frames("B_W5"), ["IMG_0001", "IMG_0002"]);
    assert_eq!(frames("C-W6"), ["shot-1", "shot-2"]);
    let b = dataset.sequence("B-W5").unwrap();
    assert_eq!(b.meta.weeks_after_germination, Some(5));
    assert_eq!(b.meta.date.as_deref(), Some("2016-05-12"));

    // The pixels come through as the cameras wrote them (8-bit, 16-bit TIFF, split RGBN).
    let a = dataset.sequence("A-W4").unwrap();
    let img = load_frame_image(&a.frames[2]).unwrap();
    assert_eq!((img.width, img.height, img.bit_depth), (40, 30, 8));
    assert_eq!(&img.rgb[..3], &[0, 0, 10]);
    assert_eq!(img.nir[5], 15);
    let img = load_frame_image(&b.frames[1]).unwrap();
    assert_eq!((img.width, img.height, img.bit_depth), (50, 20, 16));
    assert_eq!(&img.rgb[3..6], &[1000, 0, 2]);
    assert_eq!(img.nir[3], 60_000 - 6);
    assert_eq!(b.frames[0].rgb.extension().unwrap(), "tif");
    let c = dataset.sequence("C-W6").unwrap();
    let img = load_frame_image(&c.frames[0]).unwrap();
    assert_eq!((img.width, img.height, img.bit_depth), (33, 17, 16));
    assert_eq!(&img.rgb[3..6], &[1, 0, 1]);
    assert_eq!(img.nir[2], 40_002);

    // The same sequence again, spelled the folder way: refused, nothing changes.
    let before = snapshot(&ds);
    let (rgb, nir) = (cams.join("one/rgb"), cams.join("one/nir"));
    let (code, _, err) = add_pair(&ds, "A_W4", &rgb, &nir);
    assert_eq!(code, 2);
    assert!(
        err.contains("clashes with the dataset's sequence \"A-W4\""),
        "{err}"
    );
    assert_eq!(snapshot(&ds), before);

    // LabelMe files as another tool wrote them, naming the camera's file (IMG_0001_rgb.tif).
    let lm = tmp.path().join("labelme").join("B-W5");
    std::fs::create_dir_all(&lm).unwrap();
    let doc = serde_json::json!({
        "version": "5.5.0", "flags": {}, "imagePath": "../../cams/two/RGB/IMG_0001_rgb.tif",
        "imageData": null, "imageWidth": 50, "imageHeight": 20,
        "shapes": [
            {"label": "sugar_beet", "points": [[10.25, 5.5]], "group_id": null,
             "description": "", "shape_type": "point", "flags": {}, "mask": null},
            {"label": "grass_weed", "points": [[20, 2], [30, 2], [20, 12], [30, 12]],
             "group_id": null, "description": "", "shape_type": "polygon", "flags": {}, "mask": null},
            {"label": "sugar_beet", "points": [[1, 1], [4, 4]], "group_id": null,
             "description": "", "shape_type": "rectangle", "flags": {}, "mask": null},
            {"label": "crop", "points": [[40.0, 10.0]], "group_id": null,
             "description": "", "shape_type": "point", "flags": {}, "mask": null},
            {"label": "grass_weed", "points": [[2, 2], [8, 2], [8, 8], [2, 8]],
             "group_id": 7, "description": "", "shape_type": "polygon", "flags": {}, "mask": null}
        ]
    });
    let file = lm.join("IMG_0001_rgb.json");
    std::fs::write(&file, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    let (code, out, err) = run(&[
        "convert",
        s(&lm.parent().unwrap().join("B-W5")),
        "--from",
        "labelme",
        "--into",
        s(&ds),
    ]);
    assert_eq!(code, 1, "{out}{err}");
    for expected in [
        "IMG_0001_rgb.json: shape 1 (\"grass_weed\"): frame B_W5/IMG_0001: plant 2 has an invalid polygon: the polygon intersects itself",
        "IMG_0001_rgb.json: shape 2 (\"sugar_beet\"): unsupported LabelMe JSON shape \"rectangle\"",
        "IMG_0001_rgb.json: shape 3 (\"crop\"): unknown class \"crop\"",
    ] {
        assert!(err.contains(expected), "{expected:?} not in\n{err}");
    }
    assert_eq!(err.matches("left out:").count(), 3, "{err}");
    assert!(out.contains("imported 2 plants in 1 frames"), "{out}");
    let seps = |ds: &Dataset| {
        let seq = ds.sequence("B-W5").unwrap();
        let ann = ds.load_annotation(seq, &seq.frames[0]).unwrap();
        assert_eq!(ann.status, FrameStatus::Done);
        ann.plants
            .iter()
            .map(|p| (p.class.clone(), p.sep))
            .collect::<Vec<_>>()
    };
    let dataset = Dataset::open(&ds).unwrap();
    assert_eq!(
        seps(&dataset),
        [
            ("sugar_beet".to_owned(), [10.25, 5.5]),
            ("grass_weed".to_owned(), [5.0, 5.0])
        ]
    );

    // Strict: the whole import is refused, naming the LabelMe file; nothing changes.
    let before = snapshot(&ds);
    let (code, _, err) = run(&[
        "convert",
        s(&lm),
        "--from",
        "labelme",
        "--into",
        s(&ds),
        "--overwrite",
        "--strict",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("IMG_0001_rgb.json"), "{err}");
    assert_eq!(snapshot(&ds), before);

    // Repaired polygon, mapped label: only the rectangle is left out.
    let (code, out, err) = run(&[
        "convert",
        s(&lm),
        "--from",
        "labelme",
        "--into",
        s(&ds),
        "--overwrite",
        "--repair-polygons",
        "--map-label",
        "crop=sugar_beet",
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert_eq!(err.matches("left out:").count(), 1, "{err}");
    assert!(out.contains("largest simple loop"), "{out}");
    let dataset = Dataset::open(&ds).unwrap();
    let got = seps(&dataset);
    assert_eq!(got.len(), 4, "{got:?}");
    // The bow tie (20,2)-(30,2)-(20,12)-(30,12) crosses at (25, 7): its larger loop is one of
    // the two triangles, whose centroid is 10/3 px above or below the crossing.
    let (_, bow) = &got[1];
    assert!((bow[0] - 25.0).abs() < 1e-9, "{bow:?}");
    assert!(((bow[1] - 7.0).abs() - 10.0 / 3.0).abs() < 1e-9, "{bow:?}");
    assert_eq!(got[2], ("sugar_beet".to_owned(), [40.0, 10.0]));

    // --add-classes: the label becomes a class of the dataset.
    let (code, out, err) = run(&[
        "convert",
        s(&lm),
        "--from",
        "labelme",
        "--into",
        s(&ds),
        "--overwrite",
        "--repair-polygons",
        "--add-classes",
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(out.contains("added classes to dataset.json: crop"), "{out}");
    let dataset = Dataset::open(&ds).unwrap();
    assert!(dataset.meta.class("crop").is_some());
    let (code, out, err) = run(&["validate", s(&ds)]);
    assert_eq!(code, 0, "{out}{err}");
}

/// `tests/bad/add_sequence/<case>/`: the camera folders of one bad input (`rgb/` and `nir/`, or
/// `rgbn/`), `expect.txt` (fragments of the message, the first naming the file) and optionally
/// `args.txt` (more arguments, one a line).
fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad/add_sequence")
}

#[test]
fn every_bad_camera_folder_is_refused_naming_the_file_and_changes_nothing() {
    if std::env::var_os("REGENERATE").is_some() {
        regenerate_corpus(&corpus());
    }
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let (code, _, err) = run(&["new", s(&ds)]);
    assert_eq!(code, 0, "{err}");
    // A sequence the id_clash case collides with.
    let one = camera_png_pairs(&tmp.path().join("one"));
    let (code, _, err) = add_pair(&ds, "A_W4", &one.0, &one.1);
    assert_eq!(code, 0, "{err}");
    let mut cases: Vec<PathBuf> = std::fs::read_dir(corpus())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    cases.sort();
    assert!(cases.len() >= 10, "{cases:?}");
    for case in &cases {
        let name = case.file_name().unwrap().to_string_lossy().into_owned();
        let before = snapshot(&ds);
        let corpus_before = snapshot(case);
        let mut args: Vec<String> = vec!["add-sequence".into(), s(&ds).into(), "--id".into()];
        args.push(if name == "id_clash" { "A-W4" } else { "B-W5" }.into());
        if case.join("rgbn").is_dir() {
            args.extend(["--rgbn".into(), s(&case.join("rgbn")).into()]);
        } else {
            args.extend(["--rgb".into(), s(&case.join("rgb")).into()]);
            args.extend(["--nir".into(), s(&case.join("nir")).into()]);
        }
        if let Ok(extra) = std::fs::read_to_string(case.join("args.txt")) {
            args.extend(
                extra
                    .lines()
                    .filter(|l| !l.trim().is_empty())
                    .map(str::to_owned),
            );
        }
        let arg_refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, out, err) = run(&arg_refs);
        assert_eq!(code, 2, "{name}: {out}{err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        let expect: Vec<String> = std::fs::read_to_string(case.join("expect.txt"))
            .unwrap()
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(str::to_owned)
            .collect();
        assert!(!expect.is_empty(), "{name}: empty expect.txt");
        let err_slashes = err.replace('\\', "/");
        for e in &expect {
            assert!(
                err_slashes.contains(e.as_str()),
                "{name}: {e:?} not in {err}"
            );
        }
        assert_eq!(snapshot(&ds), before, "{name}: the dataset changed");
        assert_eq!(snapshot(case), corpus_before, "{name}: the input changed");
        let leftovers: Vec<_> = std::fs::read_dir(ds.join("sequences"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(leftovers.len(), 1, "{name}: {leftovers:?}");
    }
}

/// Writes the bad-input corpus (run the test with `REGENERATE=1`).
fn regenerate_corpus(root: &Path) {
    let _ = std::fs::remove_dir_all(root);
    let case = |name: &str, expect: &str| {
        let dir = root.join(name);
        for sub in ["rgb", "nir"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        std::fs::write(dir.join("expect.txt"), expect).unwrap();
        dir
    };
    let rgb8 = |p: PathBuf, w: u32, h: u32| {
        ImageBuffer::from_fn(w, h, |x, y| Rgb([x as u8, y as u8, 7u8]))
            .save(p)
            .unwrap()
    };
    let gray8 = |p: PathBuf, w: u32, h: u32| {
        ImageBuffer::from_fn(w, h, |x, _| Luma([x as u8]))
            .save(p)
            .unwrap()
    };

    let d = case(
        "no_images",
        "no images (PNG, TIFF or JPEG) in the folder\nno_images/rgb\n",
    );
    std::fs::write(d.join("rgb/README.txt"), "the camera wrote nothing\n").unwrap();
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "rgb_without_nir",
        "no RGB image pairs with a NIR image by name\nrgb_without_nir/rgb\nfirst RGB 0001.png\nfirst NIR nir_a.png\n",
    );
    rgb8(d.join("rgb/0001.png"), 8, 6);
    rgb8(d.join("rgb/0002.png"), 8, 6);
    gray8(d.join("nir/nir_a.png"), 8, 6);
    gray8(d.join("nir/nir_b.png"), 8, 6);

    let d = case(
        "nir_three_channels",
        "nir_three_channels/nir/0001.png\n3 channels that differ (first at pixel x 0, y 0)\n",
    );
    rgb8(d.join("rgb/0001.png"), 8, 6);
    rgb8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "tiff_two_samples",
        "tiff_two_samples/nir/0001.tif\nthe image's pixel layout is not supported\nsamples per pixel of 8 or 16 bits\n",
    );
    rgb8(d.join("rgb/0001.png"), 8, 6);
    std::fs::write(d.join("nir/0001.tif"), two_sample_tiff(8, 6)).unwrap();

    let d = case(
        "tiff_multipage",
        "tiff_multipage/rgb/0001.tif\na TIFF of 2 pages (images)\n",
    );
    let rgb_tiff = baseline_tiff(8, 6, 8, 3, 2, &[], 2, |p, i| (p * 100 + i % 97) as u16);
    std::fs::write(d.join("rgb/0001.tif"), rgb_tiff).unwrap();
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "tiff_four_bands_as_rgb",
        "tiff_four_bands_as_rgb/rgb/0001.tif\na TIFF of 4 bands that are not RGB + alpha\n--rgbn DIR\n",
    );
    let bands = baseline_tiff(8, 6, 16, 4, 1, &[], 1, |_, i| (i * 300) as u16);
    std::fs::write(d.join("rgb/0001.tif"), bands).unwrap();
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "empty_file",
        "empty_file/rgb/0001.png\nthe file is empty (0 bytes)\n",
    );
    std::fs::write(d.join("rgb/0001.png"), b"").unwrap();
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "huge_header",
        "huge_header/rgb/0001.png\nthe image is too large: stemmark reads frames up to 20000×20000 px\n",
    );
    std::fs::write(d.join("rgb/0001.png"), png_header_only(60_000, 60_000)).unwrap();
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "two_formats",
        "two images of frame \"0001\" in different formats\ntwo_formats/rgb/0001.jpg\ntwo_formats/rgb/0001.png\n",
    );
    rgb8(d.join("rgb/0001.png"), 8, 6);
    rgb8(d.join("rgb/0001.jpg"), 8, 6);
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "size_mismatch",
        "differ in size: RGB 8×6 in\nsize_mismatch/rgb/0001.png, NIR 6×8 in\nsize_mismatch/nir/0001.png\n",
    );
    rgb8(d.join("rgb/0001.png"), 8, 6);
    gray8(d.join("nir/0001.png"), 6, 8);

    let d = case("truncated_png", "truncated_png/nir/0001.png\n");
    rgb8(d.join("rgb/0001.png"), 8, 6);
    gray8(d.join("nir/0001.png"), 8, 6);
    let bytes = std::fs::read(d.join("nir/0001.png")).unwrap();
    std::fs::write(d.join("nir/0001.png"), &bytes[..20]).unwrap();

    let d = case(
        "gray_rgb",
        "gray_rgb/rgb/0001.png\nan RGB image needs 3 channels\n",
    );
    gray8(d.join("rgb/0001.png"), 8, 6);
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = case(
        "id_clash",
        "sequence id \"A-W4\" clashes with the dataset's sequence \"A_W4\"\n",
    );
    rgb8(d.join("rgb/0001.png"), 8, 6);
    gray8(d.join("nir/0001.png"), 8, 6);

    let d = root.join("rgbn_three_channels");
    std::fs::create_dir_all(d.join("rgbn")).unwrap();
    std::fs::write(
        d.join("expect.txt"),
        "rgbn_three_channels/rgbn/0001.png\nan RGBN image needs 4 channels (R, G, B, NIR), this one has 3\n",
    )
    .unwrap();
    rgb8(d.join("rgbn/0001.png"), 8, 6);

    let d = root.join("channel_map_mismatch");
    std::fs::create_dir_all(d.join("rgbn")).unwrap();
    std::fs::write(
        d.join("expect.txt"),
        "channel_map_mismatch/rgbn/0001.png\n--channels names 4 channels, the image has 3\n",
    )
    .unwrap();
    std::fs::write(d.join("args.txt"), "--channels\nnir,r,g,b\n").unwrap();
    rgb8(d.join("rgbn/0001.png"), 8, 6);
}

/// A little-endian baseline TIFF, `width`×`height`, 16 bits and 2 samples per pixel (gray and an
/// unspecified extra sample), uncompressed: the image crate cannot write one.
fn two_sample_tiff(width: u32, height: u32) -> Vec<u8> {
    baseline_tiff(width, height, 16, 2, 1, &[0], 1, |_, i| {
        let byte = |k: usize| (k % 251) as u16;
        byte(2 * i) | (byte(2 * i + 1) << 8)
    })
}

/// A little-endian baseline TIFF, uncompressed, one strip a page, as multispectral cameras and
/// GDAL write them (the image crate writes none of these): `pages` pages of `width`×`height` px,
/// `samples` samples of `bits` bits a pixel, the `photometric` interpretation and the
/// `ExtraSamples` values given; sample `i` of page `p` (pixel-interleaved) is `value(p, i)`.
#[allow(clippy::too_many_arguments)]
fn baseline_tiff(
    width: u32,
    height: u32,
    bits: u16,
    samples: u16,
    photometric: u16,
    extra: &[u16],
    pages: usize,
    value: impl Fn(usize, usize) -> u16,
) -> Vec<u8> {
    const SHORT: u16 = 3;
    const LONG: u16 = 4;
    let count = (width * height) as usize * usize::from(samples);
    let data_len = (count * usize::from(bits / 8)) as u32;
    let mut out = b"II*\0".to_vec();
    out.extend(8u32.to_le_bytes());
    for page in 0..pages {
        let ifd_at = out.len() as u32;
        let mut entries: Vec<(u16, u16, Vec<u32>)> = vec![
            (256, LONG, vec![width]),
            (257, LONG, vec![height]),
            (258, SHORT, vec![u32::from(bits); usize::from(samples)]),
            (259, SHORT, vec![1]),
            (262, SHORT, vec![u32::from(photometric)]),
            (273, LONG, vec![0]), // StripOffsets (filled below)
            (277, SHORT, vec![u32::from(samples)]),
            (278, LONG, vec![height]),
            (279, LONG, vec![data_len]),
            (284, SHORT, vec![1]),
        ];
        if !extra.is_empty() {
            entries.push((338, SHORT, extra.iter().map(|&e| u32::from(e)).collect()));
        }
        let bytes_of = |kind: u16, values: &[u32]| -> Vec<u8> {
            values
                .iter()
                .flat_map(|&v| {
                    if kind == SHORT {
                        (v as u16).to_le_bytes().to_vec()
                    } else {
                        v.to_le_bytes().to_vec()
                    }
                })
                .collect()
        };
        let ifd_len = 2 + entries.len() as u32 * 12 + 4;
        let mut spill_at = ifd_at + ifd_len;
        let spill_len: u32 = entries
            .iter()
            .map(|(_, kind, v)| bytes_of(*kind, v).len() as u32)
            .filter(|&n| n > 4)
            .sum();
        let data_at = spill_at + spill_len;
        let next_ifd = if page + 1 < pages {
            data_at + data_len
        } else {
            0
        };
        let mut spill = Vec::new();
        out.extend((entries.len() as u16).to_le_bytes());
        for (tag, kind, values) in &mut entries {
            if *tag == 273 {
                *values = vec![data_at];
            }
            let bytes = bytes_of(*kind, values);
            out.extend(tag.to_le_bytes());
            out.extend(kind.to_le_bytes());
            out.extend((values.len() as u32).to_le_bytes());
            if bytes.len() <= 4 {
                out.extend(&bytes);
                out.extend(std::iter::repeat_n(0u8, 4 - bytes.len()));
            } else {
                out.extend(spill_at.to_le_bytes());
                spill_at += bytes.len() as u32;
                spill.extend(bytes);
            }
        }
        out.extend(next_ifd.to_le_bytes());
        out.extend(spill);
        for i in 0..count {
            let v = value(page, i);
            if bits == 8 {
                out.push(v as u8);
            } else {
                out.extend(v.to_le_bytes());
            }
        }
    }
    out
}

/// A PNG signature and header chunk claiming `width`×`height` RGB pixels, and nothing else.
fn png_header_only(width: u32, height: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(width.to_be_bytes());
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    out.extend(13u32.to_be_bytes());
    out.extend(&ihdr);
    out.extend(crc32fast::hash(&ihdr).to_be_bytes());
    out
}

/// A camera folder of relative symbolic links (as a sync tool or `ln -s ../store/x` leaves
/// them): the dataset links the files they name, never the links, so nothing dangles once the
/// links sit in the dataset — with the default transfer and with `--link`.
#[cfg(unix)]
#[test]
fn relative_symbolic_links_in_a_camera_folder_are_followed() {
    let tmp = tempfile::tempdir().unwrap();
    let (store_rgb, store_nir) = camera_png_pairs(&tmp.path().join("store"));
    let cam = tmp.path().join("cam");
    for (sub, store) in [("rgb", &store_rgb), ("nir", &store_nir)] {
        std::fs::create_dir_all(cam.join(sub)).unwrap();
        for k in [1, 2, 10] {
            let name = format!("frame{k}.png");
            let target = Path::new("../../store").join(sub).join(&name);
            assert!(store.join(&name).exists());
            std::os::unix::fs::symlink(&target, cam.join(sub).join(&name)).unwrap();
        }
    }
    let (cam_rgb, cam_nir) = (cam.join("rgb"), cam.join("nir"));
    for (i, transfer) in [None, Some("--link")].into_iter().enumerate() {
        let ds = tmp.path().join(format!("ds{i}"));
        let (code, _, err) = run(&["new", s(&ds)]);
        assert_eq!(code, 0, "{err}");
        let mut args = vec![
            "add-sequence",
            s(&ds),
            "--id",
            "A-W4",
            "--rgb",
            s(&cam_rgb),
            "--nir",
            s(&cam_nir),
        ];
        args.extend(transfer);
        let (code, out, err) = run(&args);
        assert_eq!(code, 0, "{transfer:?}: {out}{err}");
        let (code, out, err) = run(&["validate", s(&ds)]);
        assert_eq!(code, 0, "{transfer:?}: {out}{err}");
        let dataset = Dataset::open(&ds).unwrap();
        let seq = dataset.sequence("A-W4").unwrap();
        assert_eq!(seq.frames.len(), 3);
        for frame in &seq.frames {
            let img = load_frame_image(frame).unwrap();
            assert_eq!((img.width, img.height), (40, 30), "{transfer:?}");
        }
        // Moving the camera folder away leaves the dataset whole.
        std::fs::rename(&cam, tmp.path().join("cam-moved")).unwrap();
        assert!(load_frame_image(&seq.frames[0]).is_ok(), "{transfer:?}");
        std::fs::rename(tmp.path().join("cam-moved"), &cam).unwrap();
    }
}

/// An EXIF chunk (big-endian TIFF) holding only the orientation tag.
fn exif_orientation(value: u16) -> Vec<u8> {
    let mut exif = b"MM\0\x2a\0\0\0\x08".to_vec();
    exif.extend_from_slice(&1u16.to_be_bytes()); // one IFD entry
    exif.extend_from_slice(&0x0112u16.to_be_bytes()); // Orientation
    exif.extend_from_slice(&3u16.to_be_bytes()); // SHORT
    exif.extend_from_slice(&1u32.to_be_bytes());
    exif.extend_from_slice(&value.to_be_bytes());
    exif.extend_from_slice(&[0, 0]);
    exif.extend_from_slice(&0u32.to_be_bytes()); // no next IFD
    exif
}

fn jpeg_with_orientation(path: &Path, image: &image::DynamicImage, orientation: u16) {
    use image::ImageEncoder;
    let mut bytes = Vec::new();
    let mut encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 95);
    encoder
        .set_exif_metadata(exif_orientation(orientation))
        .unwrap();
    encoder
        .write_image(
            image.as_bytes(),
            image.width(),
            image.height(),
            image.color().into(),
        )
        .unwrap();
    std::fs::write(path, bytes).unwrap();
}

/// A phone or camera that writes JPEGs with an EXIF orientation: the frame is what LabelMe shows
/// (upright), add-sequence says so, and a LabelMe point placed on that view imports onto the
/// same pixel.
#[test]
fn jpeg_frames_with_an_exif_orientation_come_in_upright() {
    let tmp = tempfile::tempdir().unwrap();
    let (rgb, nir) = (tmp.path().join("cam/rgb"), tmp.path().join("cam/nir"));
    std::fs::create_dir_all(&rgb).unwrap();
    std::fs::create_dir_all(&nir).unwrap();
    // Stored 48×32 with a bright 8×8 block at its top-left; orientation 6 (turn 90° clockwise
    // to view) puts the block at the top-right of the 32×48 upright view.
    let stored = image::DynamicImage::ImageRgb8(ImageBuffer::from_fn(48, 32, |x, y| {
        if x < 8 && y < 8 {
            Rgb([250u8, 250, 250])
        } else {
            Rgb([20u8, 60, 20])
        }
    }));
    jpeg_with_orientation(&rgb.join("IMG_0001.jpg"), &stored, 6);
    jpeg_with_orientation(&nir.join("IMG_0001.jpg"), &stored.grayscale(), 6);
    let ds = tmp.path().join("ds");
    let (code, _, err) = run(&["new", s(&ds), "--classes", "plant:point"]);
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = add_pair(&ds, "A-W4", &rgb, &nir);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("32×48"), "{out}");
    assert!(
        out.contains("2 image(s) carry an EXIF orientation") && out.contains("orientation 6"),
        "{out}"
    );
    let dataset = Dataset::open(&ds).unwrap();
    let seq = dataset.sequence("A-W4").unwrap();
    let img = load_frame_image(&seq.frames[0]).unwrap();
    assert_eq!((img.width, img.height), (32, 48));
    let rgb_at = |x: u32, y: u32| img.rgb[((y * img.width + x) * 3) as usize];
    assert!(rgb_at(28, 3) > 200, "the block is top-right when upright");
    assert!(rgb_at(3, 3) < 100, "not top-left as stored");
    assert!(img.nir[(3 * img.width + 28) as usize] > 150);

    // LabelMe shows the upright 32×48 view: a point on the block imports onto it.
    let lm = tmp.path().join("labelme/A-W4");
    std::fs::create_dir_all(&lm).unwrap();
    let doc = serde_json::json!({
        "version": "5.5.0", "flags": {}, "imagePath": "../../cam/rgb/IMG_0001.jpg",
        "imageData": null, "imageWidth": 32, "imageHeight": 48,
        "shapes": [{"label": "plant", "points": [[28.0, 3.0]], "group_id": null,
                    "description": "", "shape_type": "point", "flags": {}, "mask": null}]
    });
    std::fs::write(lm.join("IMG_0001.json"), doc.to_string()).unwrap();
    let (code, out, err) = run(&["convert", s(&lm), "--from", "labelme", "--into", s(&ds)]);
    assert_eq!(code, 0, "{out}{err}");
    let dataset = Dataset::open(&ds).unwrap();
    let seq = dataset.sequence("A-W4").unwrap();
    let ann = dataset.load_annotation(seq, &seq.frames[0]).unwrap();
    assert_eq!(ann.plants.len(), 1);
    assert_eq!(ann.plants[0].sep, [28.0, 3.0]);
    let (code, out, err) = run(&["validate", s(&ds)]);
    assert_eq!(code, 0, "{out}{err}");

    // The plantcentroids export names every image `.png`: the JPEG (turned) and a 16-bit TIFF
    // sequence come out as real PNGs holding the pixels the dataset shows.
    let (rgb, nir) = camera_tiff_suffixes(&tmp.path().join("tiff"));
    let (code, out, err) = add_pair(&ds, "B-W5", &rgb, &nir);
    assert_eq!(code, 0, "{out}{err}");
    let lm = tmp.path().join("labelme/B-W5");
    std::fs::create_dir_all(&lm).unwrap();
    let doc = serde_json::json!({
        "version": "5.5.0", "flags": {}, "imagePath": "IMG_0001_rgb.tif",
        "imageData": null, "imageWidth": 50, "imageHeight": 20,
        "shapes": [{"label": "plant", "points": [[10.0, 5.0]], "group_id": null,
                    "description": "", "shape_type": "point", "flags": {}, "mask": null}]
    });
    std::fs::write(lm.join("IMG_0001_rgb.json"), doc.to_string()).unwrap();
    let (code, out, err) = run(&["convert", s(&lm), "--from", "labelme", "--into", s(&ds)]);
    assert_eq!(code, 0, "{out}{err}");
    let out_dir = tmp.path().join("splits");
    let (code, out, err) = run(&[
        "export",
        s(&ds),
        "--train",
        "A-W4",
        "--test",
        "B-W5",
        "--format",
        "plantcentroids",
        "--out",
        s(&out_dir),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let dataset = Dataset::open(&ds).unwrap();
    for (split, id) in [("train", "A-W4"), ("test", "B-W5")] {
        let back = Dataset::open(&out_dir.join(split)).unwrap();
        let seq = back.sequence(id).unwrap();
        let src = dataset.sequence(id).unwrap();
        assert_eq!(seq.frames.len(), 1, "{split}");
        for frame in &seq.frames {
            for path in [&frame.rgb, &frame.nir] {
                let bytes = std::fs::read(path).unwrap();
                assert!(
                    bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
                    "{}",
                    path.display()
                );
            }
            let got = load_frame_image(frame).unwrap();
            let want = load_frame_image(src.frame(&frame.name).unwrap()).unwrap();
            assert_eq!(
                (got.width, got.height, got.bit_depth),
                (want.width, want.height, want.bit_depth)
            );
            assert!(
                got.rgb == want.rgb && got.nir == want.nir,
                "{split}: pixels differ"
            );
        }
    }
}

/// RGB + NIR in one TIFF as cameras and GDAL write it, through `--rgbn`: 16-bit RGB with the NIR
/// band marked "unspecified" (the image crate read 3 of its 4 samples), and 8-bit MINISBLACK of
/// 4 bands (GDAL's layout; the image crate refused it as "Unknown(32)").
#[test]
fn four_band_tiffs_as_cameras_and_gdal_write_them_come_in_with_rgbn() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let (code, _, err) = run(&["new", s(&ds)]);
    assert_eq!(code, 0, "{err}");
    let (w, h) = (10u32, 7u32);
    // Sample i of pixel k holds 1000 × (i + 1) + k, so every band is told apart.
    let value = |i: usize| (1000 * (i % 4 + 1) + i / 4) as u16;
    let camera = tmp.path().join("camera");
    std::fs::create_dir_all(&camera).unwrap();
    for k in 1..=2 {
        let tiff = baseline_tiff(w, h, 16, 4, 2, &[0], 1, |_, i| value(i) + k);
        std::fs::write(camera.join(format!("IMG_000{k}.tif")), tiff).unwrap();
    }
    let gdal = tmp.path().join("gdal");
    std::fs::create_dir_all(&gdal).unwrap();
    let tiff = baseline_tiff(w, h, 8, 4, 1, &[], 1, |_, i| ((i % 4) * 60 + i / 4) as u16);
    std::fs::write(gdal.join("tile_0001.tif"), tiff).unwrap();

    let (code, out, err) = run(&["add-sequence", s(&ds), "--id", "A-W4", "--rgbn", s(&camera)]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("2 frame(s) for sequence A-W4: 10×7 (2)"),
        "{out}"
    );
    let (code, out, err) = run(&[
        "add-sequence",
        s(&ds),
        "--id",
        "B-W5",
        "--rgbn",
        s(&gdal),
        "--channels",
        "nir,r,g,b",
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let (code, out, err) = run(&["validate", s(&ds)]);
    assert_eq!(code, 0, "{out}{err}");

    let dataset = Dataset::open(&ds).unwrap();
    let a = dataset.sequence("A-W4").unwrap();
    let img = load_frame_image(&a.frames[1]).unwrap();
    assert_eq!((img.width, img.height, img.bit_depth), (w, h, 16));
    let pixel = 13;
    assert_eq!(
        &img.rgb[3 * pixel..3 * pixel + 3],
        &[1000 + 13 + 2, 2000 + 13 + 2, 3000 + 13 + 2]
    );
    assert_eq!(img.nir[pixel], 4000 + 13 + 2);
    let b = dataset.sequence("B-W5").unwrap();
    let img = load_frame_image(&b.frames[0]).unwrap();
    assert_eq!((img.width, img.height, img.bit_depth), (w, h, 8));
    // Bands nir, r, g, b: band 0 is NIR, band 1 red, band 2 green, band 3 blue.
    assert_eq!(
        &img.rgb[3 * pixel..3 * pixel + 3],
        &[60 + 13, 120 + 13, 180 + 13]
    );
    assert_eq!(img.nir[pixel], 13);
}
