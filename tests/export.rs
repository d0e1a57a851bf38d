//! Export of splits: plans and refusals, exact transforms, ground truth from the listed SEPs,
//! sequence-disjoint splits, resumability after a cancel, the plantcentroids layout.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use image::{ImageBuffer, Luma, Rgb};
use ndarray::{Array2, Array3};
use ndarray_npy::ReadNpyExt;
use proptest::prelude::*;
use stemmark::dataset::{
    Dataset, DatasetMeta, FrameAnnotation, FrameStatus, ImageSize, Plant, SequenceMeta,
    save_annotation_file, save_dataset_meta, save_sequence_meta,
};
use stemmark::export::{
    AugmentParams, ExportError, ExportOptions, Format, InputDtype, ManifestLine, Split, SplitSpec,
    downsample_stack, plan, render_sample, run_export, sample_specs,
};
use stemmark::geometry::Point;

const W: u32 = 96;
const H: u32 = 72;

fn params() -> AugmentParams {
    AugmentParams {
        rotations: 8,
        mirrors: 2,
        crops: 2,
        crop_size: 32,
        downsample: 2,
        sigma_px: 3.0,
        seed: 42,
    }
}

fn options() -> ExportOptions {
    ExportOptions {
        augment: params(),
        ..ExportOptions::default()
    }
}

/// A plant per 100 px² or so, some near the borders, a grass-weed polygon, an uncertain plant.
fn plants(seed: u32) -> Vec<Plant> {
    let mut plants = Vec::new();
    let mut next = seed.wrapping_mul(2_654_435_761).wrapping_add(12345);
    let mut rand = || {
        next = next.wrapping_mul(1_103_515_245).wrapping_add(12345);
        f64::from(next >> 8) / f64::from(1u32 << 24)
    };
    for id in 1..=14 {
        let x = rand() * f64::from(W);
        let y = rand() * f64::from(H);
        let class = if id % 3 == 0 {
            "dicot_weed"
        } else {
            "sugar_beet"
        };
        let mut plant = Plant::point(id, class, Point::new(x, y));
        plant.uncertain = id % 5 == 0;
        plants.push(plant);
    }
    let (cx, cy) = (10.0 + rand() * 70.0, 10.0 + rand() * 50.0);
    let mut grass = Plant::point(99, "grass_weed", Point::new(cx, cy));
    grass.polygon = Some(vec![
        [cx - 3.0, cy - 2.0],
        [cx + 4.0, cy - 1.5],
        [cx + 2.5, cy + 3.0],
        [cx - 2.0, cy + 2.5],
    ]);
    plants.push(grass);
    plants.push(Plant::point(100, "sugar_beet", Point::new(0.0, 0.0)));
    plants.push(Plant::point(
        101,
        "sugar_beet",
        Point::new(f64::from(W), 30.25),
    ));
    plants
}

fn write_frame(seq_dir: &Path, name: &str, status: FrameStatus, seed: u32) {
    let rgb = seq_dir.join("rgb").join(format!("{name}.png"));
    let nir = seq_dir.join("nir").join(format!("{name}.png"));
    std::fs::create_dir_all(rgb.parent().unwrap()).unwrap();
    std::fs::create_dir_all(nir.parent().unwrap()).unwrap();
    ImageBuffer::from_fn(W, H, |x, y| {
        Rgb([(x * 3 + seed) as u8, (y * 5) as u8, ((x * y) % 251) as u8])
    })
    .save(&rgb)
    .unwrap();
    ImageBuffer::from_fn(W, H, |x, y| Luma([((x + 2 * y + seed) % 256) as u8]))
        .save(&nir)
        .unwrap();
    let mut ann = FrameAnnotation::new(ImageSize {
        width: W,
        height: H,
    });
    ann.status = status;
    ann.plants = plants(seed);
    let meta = DatasetMeta::new("export test");
    save_annotation_file(
        &seq_dir.join("annotations").join(format!("{name}.json")),
        &ann,
        Some(&meta),
        Some(ann.image),
    )
    .unwrap();
}

/// A-W4: three done frames; B-W5: a reviewed and a done frame; C-W6: one in progress;
/// D-W7: one done and one unlabelled.
fn dataset(root: &Path) -> Dataset {
    save_dataset_meta(root, &DatasetMeta::new("export test")).unwrap();
    let seqs: [(&str, &[(&str, FrameStatus)]); 4] = [
        (
            "A-W4",
            &[
                ("0001", FrameStatus::Done),
                ("0002", FrameStatus::Done),
                ("0003", FrameStatus::Done),
            ],
        ),
        (
            "B-W5",
            &[("0001", FrameStatus::Reviewed), ("0002", FrameStatus::Done)],
        ),
        ("C-W6", &[("0001", FrameStatus::InProgress)]),
        (
            "D-W7",
            &[
                ("0001", FrameStatus::Done),
                ("0002", FrameStatus::Unlabelled),
            ],
        ),
    ];
    let mut seed = 0;
    for (id, frames) in seqs {
        let dir = root.join("sequences").join(id.replace('-', "_"));
        let meta = SequenceMeta {
            schema_version: 1,
            id: id.to_owned(),
            weeks_after_germination: None,
            date: None,
            field: None,
            notes: None,
            extra: Default::default(),
        };
        save_sequence_meta(&dir, &meta).unwrap();
        for (name, status) in frames {
            seed += 17;
            write_frame(&dir, name, *status, seed);
        }
    }
    Dataset::open(root).unwrap()
}

fn spec(train: &[&str], test: &[&str]) -> SplitSpec {
    let list = |l: &[&str]| Some(l.iter().map(|s| s.to_string()).collect());
    SplitSpec::new(list(train), None, list(test))
}

fn no_progress(_: usize, _: usize) {}

fn read_manifest(out: &Path) -> Vec<ManifestLine> {
    std::fs::read_to_string(out.join("manifest.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Every file under `dir`, relative path → bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.insert(
                    p.strip_prefix(dir).unwrap().to_owned(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    files
}

/// A sample's placement written out from the augmentation parameters alone (DESIGN §4.5), not
/// from the implementation's matrices: M = F · R(θ), R turning the content counter-clockwise on
/// screen (y down), F flipping x when mirrored; a full-resolution point p lands at
/// s = M (p / k − t) + c, t the window's centre in the downsampled frame, c the sample's centre.
struct Placement {
    m: [[f64; 2]; 2],
    k: f64,
    t: [f64; 2],
    c: f64,
}

impl Placement {
    fn new(angle_deg: f64, mirrored: bool, k: u32, crop_size: u32, t: [f64; 2]) -> Placement {
        let theta = angle_deg.to_radians();
        let f = if mirrored { -1.0 } else { 1.0 };
        Placement {
            m: [
                [f * theta.cos(), f * theta.sin()],
                [-theta.sin(), theta.cos()],
            ],
            k: f64::from(k),
            t,
            c: f64::from(crop_size) / 2.0,
        }
    }

    /// Asserts that `matrix` is this placement's s = M (p / k − t) + c.
    fn assert_is(&self, matrix: &[[f64; 3]; 3], what: &str) {
        let (m, k, c) = (self.m, self.k, self.c);
        let tx = c - (m[0][0] * self.t[0] + m[0][1] * self.t[1]);
        let ty = c - (m[1][0] * self.t[0] + m[1][1] * self.t[1]);
        let expected = [
            [m[0][0] / k, m[0][1] / k, tx],
            [m[1][0] / k, m[1][1] / k, ty],
            [0.0, 0.0, 1.0],
        ];
        for (got, want) in matrix.iter().flatten().zip(expected.iter().flatten()) {
            assert!(
                (got - want).abs() < 1e-9,
                "{what}: transform {matrix:?}, expected {expected:?}"
            );
        }
    }

    /// M from the manifest's angle and mirror flag; t from the manifest's translation (the only
    /// thing random in it), checked to put the window's corner on whole pixels of the
    /// downsampled frame, inside it; then the whole matrix checked.
    fn of(line: &ManifestLine, params: &AugmentParams, frame: [u32; 2]) -> Placement {
        let mut place = Placement::new(
            line.rotation_deg,
            line.mirrored,
            params.downsample,
            params.crop_size,
            [0.0, 0.0],
        );
        // c − M t = translation, and M is orthogonal: t = Mᵀ (c − translation).
        let (m, c) = (place.m, place.c);
        let (dx, dy) = (c - line.transform[0][2], c - line.transform[1][2]);
        place.t = [m[0][0] * dx + m[1][0] * dy, m[0][1] * dx + m[1][1] * dy];
        for (axis, full) in frame.iter().enumerate() {
            let corner = place.t[axis] - c;
            let room = f64::from(full / params.downsample) - f64::from(params.crop_size);
            assert!(room >= 0.0, "the test's frames are larger than its crops");
            assert!(
                (corner - corner.round()).abs() < 1e-9 && (0.0..=room).contains(&corner.round()),
                "{}: window corner {corner} on axis {axis}",
                line.id
            );
        }
        place.assert_is(&line.transform, &line.id);
        place
    }

    /// Full-resolution source point → sample point.
    fn forward(&self, p: Point) -> Point {
        let (x, y) = (p.x / self.k - self.t[0], p.y / self.k - self.t[1]);
        Point::new(
            self.m[0][0] * x + self.m[0][1] * y + self.c,
            self.m[1][0] * x + self.m[1][1] * y + self.c,
        )
    }

    /// Sample point → downsampled-frame point (Mᵀ, M being orthogonal).
    fn back(&self, s: Point) -> Point {
        let (x, y) = (s.x - self.c, s.y - self.c);
        Point::new(
            self.m[0][0] * x + self.m[1][0] * y + self.t[0],
            self.m[0][1] * x + self.m[1][1] * y + self.t[1],
        )
    }
}

/// A frame's four channels read from its PNG files and area-averaged by `k` (values in [0, 1]),
/// written out here rather than taken from the exporter: `[channel][row][col]`.
fn downsampled_channels(frame: &stemmark::dataset::Frame, k: u32) -> Vec<Vec<Vec<f64>>> {
    let rgb = image::open(&frame.rgb).unwrap().to_rgb8();
    let nir = image::open(&frame.nir).unwrap().to_luma8();
    let (w, h) = (rgb.width() / k, rgb.height() / k);
    (0..4)
        .map(|channel| {
            (0..h)
                .map(|row| {
                    (0..w)
                        .map(|col| {
                            let mut sum = 0.0;
                            for y in row * k..(row + 1) * k {
                                for x in col * k..(col + 1) * k {
                                    sum += f64::from(match channel {
                                        3 => nir.get_pixel(x, y)[0],
                                        c => rgb.get_pixel(x, y)[c],
                                    });
                                }
                            }
                            sum / f64::from(k * k) / 255.0
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// Bilinear value of `plane` at a downsampled-frame point, border pixels repeated: the point
/// is clamped to the span of the pixel centres, then weighted by a tent over the centres.
fn bilinear(plane: &[Vec<f64>], d: Point) -> f64 {
    let (h, w) = (plane.len(), plane[0].len());
    let u = (d.x - 0.5).clamp(0.0, (w - 1) as f64);
    let v = (d.y - 0.5).clamp(0.0, (h - 1) as f64);
    let tent = |z: f64| (1.0 - z.abs()).max(0.0);
    // Only the centres within one pixel have a weight.
    let near = |z: f64, n: usize| (z.floor() as usize)..((z.floor() as usize + 2).min(n));
    let mut value = 0.0;
    for row in near(v, h) {
        for col in near(u, w) {
            value += tent(v - row as f64) * tent(u - col as f64) * plane[row][col];
        }
    }
    value
}

fn exact_gt(size: usize, seps: &[Point], sigma: f64) -> Array2<f64> {
    Array2::from_shape_fn((size, size), |(i, j)| {
        let c = Point::new(j as f64 + 0.5, i as f64 + 0.5);
        seps.iter()
            .map(|&p| (-c.distance_squared(p) / (2.0 * sigma * sigma)).exp())
            .fold(0.0, f64::max)
    })
}

#[test]
fn plan_counts_and_leaves_out_unfinished_frames() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    let p = plan(&ds, &spec(&["A_W4", "D-W7"], &["B-W5"]), &options()).unwrap();
    assert_eq!(p.frame_count(Split::Train), 4);
    assert_eq!(p.frame_count(Split::Test), 2);
    assert_eq!(p.frame_count(Split::Val), 0);
    assert_eq!(p.sample_count(Split::Train), 4 * 32);
    assert_eq!(p.left_out.len(), 1);
    assert_eq!(p.left_out[0].sequence, "D-W7");
    assert_eq!(p.left_out[0].status, FrameStatus::Unlabelled);
    // Exact for the npy files: 3 headers of 128 bytes, 4 + 4 + 1 bytes per pixel.
    assert_eq!(p.bytes_per_sample(), 3 * 128 + 9 * 32 * 32);

    let all = ExportOptions {
        include_unfinished: true,
        ..options()
    };
    let p = plan(&ds, &spec(&["A-W4", "D-W7", "C-W6"], &["B-W5"]), &all).unwrap();
    assert!(p.left_out.is_empty());
    assert_eq!(p.frame_count(Split::Train), 6);
}

#[test]
fn plan_refuses_bad_splits() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    let err = plan(&ds, &spec(&["A-W4", "Z-W9"], &["B-W5"]), &options()).unwrap_err();
    assert!(matches!(err, ExportError::UnknownSequence { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("Z-W9") && msg.contains("A-W4, B-W5"), "{msg}");

    let err = plan(&ds, &spec(&["A-W4", "B_W5"], &["B-W5"]), &options()).unwrap_err();
    assert!(
        matches!(err, ExportError::SequenceInTwoSplits { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("B-W5"), "{err}");

    let err = plan(&ds, &spec(&["A-W4"], &[]), &options()).unwrap_err();
    assert!(
        matches!(
            err,
            ExportError::EmptySplit {
                split: Split::Test,
                ..
            }
        ),
        "{err}"
    );

    // Only an in-progress frame: empty once unfinished frames are left out.
    let err = plan(&ds, &spec(&["A-W4"], &["C-W6"]), &options()).unwrap_err();
    assert!(err.to_string().contains("include-unfinished"), "{err}");

    let err = plan(&ds, &SplitSpec::default(), &options()).unwrap_err();
    assert!(matches!(err, ExportError::NoSplits));

    let bad = ExportOptions {
        augment: AugmentParams {
            mirrors: 3,
            ..params()
        },
        ..options()
    };
    let err = plan(&ds, &spec(&["A-W4"], &["B-W5"]), &bad).unwrap_err();
    assert!(err.to_string().contains("mirrors"), "{err}");
}

#[test]
fn splits_from_file() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path());
    std::fs::write(
        dir.path().join("splits.json"),
        r#"{"train": ["A-W4"], "test": ["B_W5"]}"#,
    )
    .unwrap();
    let s = stemmark::export::read_splits_file(dir.path()).unwrap();
    let p = plan(&ds, &s, &options()).unwrap();
    assert_eq!(p.split(Split::Test).unwrap().sequences, vec!["B-W5"]);
    std::fs::write(dir.path().join("splits.json"), r#"{"train": "A-W4"}"#).unwrap();
    let err = stemmark::export::read_splits_file(dir.path()).unwrap_err();
    assert!(err.to_string().contains("splits.json"), "{err}");
}

#[test]
fn export_samples_transform_exactly_and_ground_truth_matches_listed_seps() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("ds"));
    let p = plan(&ds, &spec(&["A-W4"], &["B-W5"]), &options()).unwrap();
    let out = dir.path().join("out");
    let summary = run_export(&p, &out, &no_progress, &AtomicBool::new(false)).unwrap();
    assert_eq!(summary.written, 5 * 32);
    let lines = read_manifest(&out);
    assert_eq!(lines.len(), 5 * 32);

    // The source plants of every frame, by (sequence, frame, plant id).
    let mut source: HashMap<(String, String, u64), Plant> = HashMap::new();
    for (_, f) in p.frames() {
        for plant in &f.annotation.plants {
            source.insert(
                (f.sequence.clone(), f.frame.name.clone(), plant.id),
                plant.clone(),
            );
        }
    }
    let mut splits_of_sequence: HashMap<String, HashSet<Split>> = HashMap::new();
    let mut bytes = 0;
    let mut frames: HashMap<(String, String), Vec<Vec<Vec<f64>>>> = HashMap::new();
    let (mut seen_inside, mut checked_pixels) = (0, 0);
    for line in &lines {
        splits_of_sequence
            .entry(line.sequence.clone())
            .or_default()
            .insert(line.split);
        let place = Placement::of(line, &params(), [W, H]);
        assert_eq!(
            line.id,
            format!(
                "{}_{}_r{}_m{}_c{}",
                line.sequence,
                line.frame,
                (line.rotation_deg * f64::from(params().rotations) / 360.0).round(),
                u8::from(line.mirrored),
                line.crop
            )
        );
        let lists = [
            &line.seps,
            &line.context_seps,
            &line.outer_context_seps,
            &line.uncertain_seps,
        ];
        for sep in lists.into_iter().flatten() {
            let plant = &source[&(line.sequence.clone(), line.frame.clone(), sep.plant_id)];
            let expected = place.forward(plant.sep_point());
            assert!(
                expected.distance(Point::new(sep.x, sep.y)) < 1e-6,
                "{}: plant {} listed at ({}, {}), lands at {expected:?}",
                line.id,
                sep.plant_id,
                sep.x,
                sep.y
            );
            assert_eq!(sep.class, plant.class);
        }
        // Every certain plant that lands inside the sample is listed in `seps`.
        for ((seq, frame, id), plant) in &source {
            let s = place.forward(plant.sep_point());
            let inside = (0.0..=32.0).contains(&s.x) && (0.0..=32.0).contains(&s.y);
            if *seq == line.sequence && *frame == line.frame && inside && !plant.uncertain {
                assert!(
                    line.seps.iter().any(|sep| sep.plant_id == *id),
                    "{}: plant {id} at {s:?} is not listed",
                    line.id
                );
                seen_inside += 1;
            }
        }
        for sep in &line.uncertain_seps {
            assert!(source[&(line.sequence.clone(), line.frame.clone(), sep.plant_id)].uncertain);
        }
        for sep in &line.seps {
            assert!((0.0..=32.0).contains(&sep.x) && (0.0..=32.0).contains(&sep.y));
        }

        let gt_path = out.join(&line.files["gt"]);
        let gt = Array2::<f32>::read_npy(std::fs::File::open(&gt_path).unwrap()).unwrap();
        assert_eq!(gt.dim(), (32, 32));
        let listed: Vec<Point> = line
            .seps
            .iter()
            .chain(&line.context_seps)
            .chain(&line.outer_context_seps)
            .map(|s| Point::new(s.x, s.y))
            .collect();
        let exact = exact_gt(32, &listed, 3.0);
        for ((i, j), &v) in gt.indexed_iter() {
            assert!(
                (f64::from(v) - exact[[i, j]]).abs() <= 1e-6,
                "{} at ({i}, {j}): {v} vs {}",
                line.id,
                exact[[i, j]]
            );
        }
        let input =
            Array3::<u8>::read_npy(std::fs::File::open(out.join(&line.files["input"])).unwrap())
                .unwrap();
        assert_eq!(input.dim(), (4, 32, 32));
        let mask =
            Array2::<u8>::read_npy(std::fs::File::open(out.join(&line.files["mask"])).unwrap())
                .unwrap();
        assert_eq!(mask.dim(), (32, 32));
        assert!(mask.iter().all(|&m| m <= 1));
        let valid = mask.iter().filter(|&&m| m == 1).count() as f64 / 1024.0;
        assert!((valid - line.valid_fraction).abs() < 1e-12);
        // 48 × 36 downsampled frames and 32 px crops: the inscribed disc is always inside.
        assert!(
            line.valid_fraction >= std::f64::consts::FRAC_PI_4 - 0.03,
            "{}",
            line.id
        );
        for (k, &m) in mask.iter().enumerate() {
            if m == 0 {
                assert!((0..4).all(|c| input[[c, k / 32, k % 32]] == 0));
            }
        }
        // Every pixel against the source frame resampled here, from the PNG files.
        let channels = frames
            .entry((line.sequence.clone(), line.frame.clone()))
            .or_insert_with(|| {
                let seq = ds.sequence(&line.sequence).unwrap();
                downsampled_channels(seq.frame(&line.frame).unwrap(), 2)
            });
        let (dw, dh) = (f64::from(W / 2), f64::from(H / 2));
        for ((i, j), &m) in mask.indexed_iter() {
            let d = place.back(Point::new(j as f64 + 0.5, i as f64 + 0.5));
            let on_border = [d.x, d.y, d.x - dw, d.y - dh]
                .iter()
                .any(|v| v.abs() < 1e-9);
            if on_border {
                continue;
            }
            let inside = (0.0..=dw).contains(&d.x) && (0.0..=dh).contains(&d.y);
            assert_eq!(
                m == 1,
                inside,
                "{} mask at ({i}, {j}), source {d:?}",
                line.id
            );
            if !inside {
                continue;
            }
            for (c, plane) in channels.iter().enumerate() {
                let expected = (bilinear(plane, d) * 255.0).round();
                let got = f64::from(input[[c, i, j]]);
                assert!(
                    (got - expected).abs() <= 1.0,
                    "{} channel {c} at ({i}, {j}): {got}, the source frame at {d:?} gives {expected}",
                    line.id
                );
                checked_pixels += 1;
            }
        }
        for f in line.files.values() {
            bytes += std::fs::metadata(out.join(f)).unwrap().len();
        }
    }
    assert_eq!(bytes, p.bytes_per_sample() * lines.len() as u64);
    // The checks above saw plants and pixels (a 45° sample keeps about 80 % of its pixels).
    assert!(
        seen_inside >= lines.len(),
        "{seen_inside} plants inside samples"
    );
    assert!(
        checked_pixels >= lines.len() * 4 * 800,
        "{checked_pixels} pixels"
    );
    // No sequence in two splits.
    assert!(splits_of_sequence.values().all(|s| s.len() == 1));
    assert_eq!(splits_of_sequence["A-W4"], HashSet::from([Split::Train]));
    let description: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("export.json")).unwrap()).unwrap();
    assert_eq!(description["complete"], true);
    assert_eq!(description["augment"]["seed"], 42);
    assert_eq!(description["samples"], 160);
}

#[test]
fn interrupted_export_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("ds"));
    let p = plan(&ds, &spec(&["A-W4", "D-W7"], &["B-W5"]), &options()).unwrap();
    let reference = dir.path().join("reference");
    run_export(&p, &reference, &no_progress, &AtomicBool::new(false)).unwrap();

    let out = dir.path().join("out");
    let cancel = AtomicBool::new(false);
    let stop_early = |done: usize, _total: usize| {
        if done >= 45 {
            cancel.store(true, Ordering::Relaxed);
        }
    };
    let err = run_export(&p, &out, &stop_early, &cancel).unwrap_err();
    assert!(matches!(err, ExportError::Cancelled { .. }), "{err}");
    let partial = read_manifest(&out);
    assert!(
        partial.len() >= 45 && partial.len() < 6 * 32,
        "{}",
        partial.len()
    );
    // Simulate a crash on top: a torn manifest line and a leftover temporary file.
    let mut manifest = std::fs::read(out.join("manifest.jsonl")).unwrap();
    manifest.extend_from_slice(br#"{"id": "A-W4_0003_r7_m1_c1", "spl"#);
    std::fs::write(out.join("manifest.jsonl"), manifest).unwrap();
    std::fs::write(out.join("train").join(".stemmark-abc.tmp"), b"half").unwrap();
    // And a sample whose line made it to the disk but whose ground truth did not (sample files
    // are not flushed one by one): the rerun sees its size is wrong and writes it again.
    let cut = out.join(&partial[0].files["gt"]);
    assert_eq!(
        std::fs::metadata(&cut).unwrap().len(),
        partial[0].file_bytes["gt"]
    );
    std::fs::write(&cut, b"").unwrap();

    let seen = std::sync::Mutex::new(Vec::new());
    let record = |done: usize, total: usize| seen.lock().unwrap().push((done, total));
    let summary = run_export(&p, &out, &record, &AtomicBool::new(false)).unwrap();
    assert_eq!(summary.skipped, partial.len() - 1);
    assert_eq!(summary.written + summary.skipped, 6 * 32);
    let seen = seen.into_inner().unwrap();
    assert_eq!(seen.len(), 6 * 32);
    assert!(seen.iter().any(|&(d, t)| d == t && t == 6 * 32));
    assert_eq!(tree(&out), tree(&reference));

    // A rerun of a complete export changes nothing.
    let summary = run_export(&p, &out, &no_progress, &AtomicBool::new(false)).unwrap();
    assert_eq!(summary.written, 0);
    assert_eq!(tree(&out), tree(&reference));

    // Other parameters into the same folder are refused, and nothing changes.
    let other = plan(
        &ds,
        &spec(&["A-W4", "D-W7"], &["B-W5"]),
        &ExportOptions {
            augment: AugmentParams {
                seed: 1,
                ..params()
            },
            ..options()
        },
    )
    .unwrap();
    let err = run_export(&other, &out, &no_progress, &AtomicBool::new(false)).unwrap_err();
    assert!(matches!(err, ExportError::DifferentExport { .. }), "{err}");
    assert!(err.to_string().contains("augment"), "{err}");
    assert_eq!(tree(&out), tree(&reference));
}

#[test]
fn a_rerun_redoes_the_samples_of_a_frame_whose_annotation_changed() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let ds = dataset(&root);
    let p = plan(&ds, &spec(&["A-W4"], &["B-W5"]), &options()).unwrap();
    let out = dir.path().join("out");
    run_export(&p, &out, &no_progress, &AtomicBool::new(false)).unwrap();

    // The first plant of A-W4/0002 becomes uncertain: it leaves that frame's ground truth.
    let seq = ds.sequence("A-W4").unwrap();
    let frame = seq.frame("0002").unwrap();
    let mut ann = ds.load_annotation(seq, frame).unwrap();
    ann.plants[0].uncertain = true;
    save_annotation_file(&frame.annotation, &ann, Some(&ds.meta), Some(ann.image)).unwrap();
    let ds = Dataset::open(&root).unwrap();
    let changed = plan(&ds, &spec(&["A-W4"], &["B-W5"]), &options()).unwrap();
    let summary = run_export(&changed, &out, &no_progress, &AtomicBool::new(false)).unwrap();
    assert_eq!(summary.written, changed.samples_per_frame());
    let fresh = dir.path().join("fresh");
    run_export(&changed, &fresh, &no_progress, &AtomicBool::new(false)).unwrap();
    assert_eq!(tree(&out), tree(&fresh));
}

#[test]
fn foreign_output_folder_is_refused_and_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("ds"));
    let p = plan(&ds, &spec(&["A-W4"], &["B-W5"]), &options()).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("thesis.tex"), b"precious").unwrap();
    let before = tree(&out);
    let err = run_export(&p, &out, &no_progress, &AtomicBool::new(false)).unwrap_err();
    assert!(matches!(err, ExportError::ForeignOutput { .. }), "{err}");
    assert!(err.to_string().contains("thesis.tex"), "{err}");
    assert_eq!(tree(&out), before);
}

#[test]
fn float32_inputs_hold_values_in_unit_range() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("ds"));
    let opts = ExportOptions {
        dtype: InputDtype::Float32,
        augment: AugmentParams {
            rotations: 4,
            mirrors: 1,
            crops: 1,
            ..params()
        },
        ..options()
    };
    let p = plan(&ds, &spec(&["D-W7"], &["B-W5"]), &opts).unwrap();
    let out = dir.path().join("out");
    run_export(&p, &out, &no_progress, &AtomicBool::new(false)).unwrap();
    let lines = read_manifest(&out);
    assert_eq!(lines.len(), 3 * 4);
    for line in &lines {
        let input =
            Array3::<f32>::read_npy(std::fs::File::open(out.join(&line.files["input"])).unwrap())
                .unwrap();
        assert_eq!(input.dim(), (4, 32, 32));
        assert!(input.iter().all(|v| (0.0..=1.0).contains(v)));
    }
    assert_eq!(
        std::fs::metadata(out.join(&lines[0].files["input"]))
            .unwrap()
            .len(),
        128 + 16 * 32 * 32
    );
}

#[test]
fn plantcentroids_layout_reads_back_quantised() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(&dir.path().join("ds"));
    let opts = ExportOptions {
        format: Format::Plantcentroids,
        ..options()
    };
    let p = plan(&ds, &spec(&["A-W4"], &["B-W5"]), &opts).unwrap();
    assert_eq!(p.sample_count(Split::Train), 3);
    let out = dir.path().join("out");
    run_export(&p, &out, &no_progress, &AtomicBool::new(false)).unwrap();
    assert!(out.join("train/A_W4/rgb_undistorted/0001.png").is_file());
    assert!(out.join("test/B_W5/label_sparse/0002.png").is_file());
    let back = Dataset::open(&out.join("train")).unwrap();
    let seq = back.sequence("A-W4").unwrap();
    let src_seq = ds.sequence("A-W4").unwrap();
    for frame in &seq.frames {
        let ann = back.load_annotation(seq, frame).unwrap();
        let src_frame = src_seq.frame(&frame.name).unwrap();
        let src = ds.load_annotation(src_seq, src_frame).unwrap();
        let mut expected: Vec<[f64; 2]> = src
            .certain_seps()
            .iter()
            .map(|p| {
                let x = p.x.floor().min(f64::from(W - 1));
                let y = p.y.floor().min(f64::from(H - 1));
                [x + 0.5, y + 0.5]
            })
            .collect();
        expected.sort_by(|a, b| (a[1], a[0]).partial_cmp(&(b[1], b[0])).unwrap());
        expected.dedup();
        let got: Vec<[f64; 2]> = ann.plants.iter().map(|p| p.sep).collect();
        assert_eq!(got, expected);
        assert_eq!(
            std::fs::read(&frame.rgb).unwrap(),
            std::fs::read(&src_frame.rgb).unwrap()
        );
    }
    assert_eq!(read_manifest(&out).len(), 5);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// On random frames, SEPs and factors: every sample's SEPs map back through the inverse
    /// transform to the source within 1e-6 px, and its ground truth is the exact formula over
    /// the transformed SEPs within 1e-6.
    #[test]
    fn transforms_invert_and_ground_truth_is_exact(
        width in 20u32..90,
        height in 20u32..90,
        rotations in 1u32..9,
        mirrors in 1u32..3,
        crop_size in 4u32..24,
        downsample in 1u32..4,
        sigma in 0.5f64..6.0,
        seed in any::<u64>(),
        seps in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 0..8),
    ) {
        let params = AugmentParams { rotations, mirrors, crops: 2, crop_size, downsample, sigma_px: sigma, seed };
        let seps: Vec<Point> = seps.iter().map(|&(x, y)| Point::new(x * f64::from(width), y * f64::from(height))).collect();
        let n = (width * height) as usize;
        let image = stemmark::dataset::FrameImage {
            width, height, bit_depth: 8,
            rgb: (0..3 * n).map(|v| (v % 256) as u16).collect(),
            nir: (0..n).map(|v| (v * 3 % 256) as u16).collect(),
            source_depth: [8; 2],
        };
        let stacked = downsample_stack(&image, downsample);
        let planes: Vec<Vec<Vec<f64>>> = (0..4)
            .map(|c| {
                stacked
                    .pixels
                    .chunks(stacked.width.max(1))
                    .map(|row| row.iter().map(|p| f64::from(p[c])).collect())
                    .collect()
            })
            .collect();
        let half = f64::from(crop_size) / 2.0;
        for spec in sample_specs(&params, "A-W4", "0001", width, height) {
            // The placement from the spec's angle, mirror and window corner alone.
            let origin = spec.window_origin.map(|o| o as f64 + half);
            let place = Placement::new(spec.angle_deg, spec.mirrored, downsample, crop_size, origin);
            place.assert_is(&spec.transform.matrix, "sample spec");
            let moved: Vec<Point> = seps.iter().map(|&p| spec.transform.apply(p)).collect();
            for (p, q) in seps.iter().zip(&moved) {
                prop_assert!(place.forward(*p).distance(*q) < 1e-6);
            }
            let sample = render_sample(&stacked, &spec, &seps, &params).unwrap();
            let exact = exact_gt(crop_size as usize, &moved, sigma);
            for ((i, j), &v) in sample.gt.indexed_iter() {
                prop_assert!((f64::from(v) - exact[[i, j]]).abs() <= 1e-6);
            }
            prop_assert!(sample.mask.iter().all(|&m| m <= 1));
            // Valid pixels are those whose centre maps inside the downsampled frame; each is the
            // bilinear value there, whatever the angle.
            let side = crop_size as usize;
            let plane = side * side;
            for i in 0..side {
                for j in 0..side {
                    let d = place.back(Point::new(j as f64 + 0.5, i as f64 + 0.5));
                    let inside = d.x >= 0.0 && d.y >= 0.0 && d.x <= stacked.width as f64 && d.y <= stacked.height as f64;
                    let valid = sample.mask[i * side + j] == 1;
                    // Rounding may move a centre exactly on the border either way.
                    let on_border = [d.x, d.y, d.x - stacked.width as f64, d.y - stacked.height as f64].iter().any(|v| v.abs() < 1e-9);
                    prop_assert!(valid == inside || on_border);
                    if valid && !on_border {
                        for (c, source) in planes.iter().enumerate() {
                            let got = f64::from(sample.input[c * plane + i * side + j]);
                            let want = bilinear(source, d);
                            prop_assert!((got - want).abs() < 1e-5, "{:?} ({}, {}) c{}: {} vs {}", spec, i, j, c, got, want);
                        }
                    }
                }
            }
        }
    }
}
