//! The synthetic field generator, through its public API and the files it writes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use stemmark::dataset::model::{DatasetMeta, FrameAnnotation, FrameStatus, SequenceMeta};
use stemmark::geometry::polygon_sep_of;
use stemmark::synthetic::{
    GSD_MM_PER_PX, Pose, SynthConfig, SynthError, YAW_ERROR_SIGMA_RAD, frame_statistics,
    generate_dataset, median_statistics, render_frame,
};

/// Frame size of the small datasets.
const W: u32 = 640;
const H: u32 = 400;

/// A small dataset: two runs of field A (weeks 4 and 5) and a late field, small frames.
fn small_config(seed: u64) -> SynthConfig {
    SynthConfig {
        seed,
        sequences: vec!["A-W4".into(), "B-W8".into(), "E-W5".into()],
        frames: 4,
        width: W,
        height: H,
        fields: BTreeMap::from([("E-W5".to_owned(), "A".to_owned())]),
        ..SynthConfig::default()
    }
}

/// Every file under `root`, relative, sorted.
fn files(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push(path.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

fn generate(config: &SynthConfig, out: &Path) {
    generate_dataset(config, out, &|_, _| {}).unwrap();
}

/// The poses of `poses.csv` (with the error model's covariance on every row) or
/// `poses_true.csv` (without).
fn read_poses(path: &Path) -> Vec<Pose> {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let recorded = path.ends_with("poses.csv");
    let mut header = vec!["frame", "x_m", "y_m", "yaw_rad"];
    if recorded {
        header.extend(["cov_xx_m2", "cov_xy_m2", "cov_yy_m2", "cov_yaw_rad2"]);
    }
    assert_eq!(reader.headers().unwrap(), header);
    let var = stemmark::synthetic::pose_error_variance_m2();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            if recorded {
                let cov: Vec<f64> = (4..8).map(|c| r[c].parse().unwrap()).collect();
                assert_eq!(cov, [var, 0.0, var, YAW_ERROR_SIGMA_RAD.powi(2)]);
            }
            Pose {
                x_m: r[1].parse().unwrap(),
                y_m: r[2].parse().unwrap(),
                yaw_rad: r[3].parse().unwrap(),
            }
        })
        .collect()
}

fn read_annotation(path: &Path) -> FrameAnnotation {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// DESIGN §4.6: the ground point of image point (u, v) seen from `pose`.
fn ground(pose: &Pose, meta: &DatasetMeta, sep: [f64; 2]) -> [f64; 2] {
    let cam = meta.camera.as_ref().unwrap();
    let a = (sep[0] - cam.cx_px) * cam.height_m / cam.fx_px;
    let b = (sep[1] - cam.cy_px) * cam.height_m / cam.fy_px;
    let (s, c) = pose.yaw_rad.sin_cos();
    [pose.x_m + c * a - s * b, pose.y_m + s * a + c * b]
}

#[test]
fn same_seed_same_bytes_whatever_the_threads() {
    let config = small_config(7);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    generate(&config, a.path());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| generate(&config, b.path()));
    let list = files(a.path());
    assert_eq!(list, files(b.path()));
    // dataset.json, 3 × (sequence.json, poses, poses_true, landmarks_true, 4 × 3 frame files).
    assert_eq!(list.len(), 1 + 3 * (4 + 4 * 3));
    for rel in &list {
        let x = std::fs::read(a.path().join(rel)).unwrap();
        let y = std::fs::read(b.path().join(rel)).unwrap();
        assert!(x == y, "{} differs", rel.display());
    }
}

#[test]
fn a_frame_does_not_depend_on_how_many_follow() {
    let short = small_config(5);
    let long = SynthConfig {
        frames: 9,
        ..short.clone()
    };
    let a = render_frame(&short, "E-W5", 2).unwrap();
    let b = render_frame(&long, "E-W5", 2).unwrap();
    assert_eq!(a.rgb, b.rgb);
    assert_eq!(a.nir, b.nir);
    assert_eq!(a.annotation, b.annotation);
    assert_eq!(a.pose_recorded, b.pose_recorded);
}

#[test]
fn different_seed_different_images() {
    let a = render_frame(&small_config(1), "A-W4", 0).unwrap();
    let b = render_frame(&small_config(2), "A-W4", 0).unwrap();
    assert_ne!(a.rgb, b.rgb);
    assert_ne!(a.nir, b.nir);
}

#[test]
fn dataset_layout_annotations_and_two_runs() {
    let config = small_config(11);
    let dir = tempfile::tempdir().unwrap();
    let progress = std::cell::RefCell::new(Vec::new());
    let summary = generate_dataset(&config, dir.path(), &|done, total| {
        progress.borrow_mut().push((done, total));
    })
    .unwrap();
    assert_eq!(summary.sequences, 3);
    assert_eq!(summary.frames, 12);
    assert_eq!(
        progress.borrow().last().copied(),
        Some((12, 12)),
        "progress ends at the total"
    );
    assert!(summary.plants > 0);

    let meta: DatasetMeta =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("dataset.json")).unwrap())
            .unwrap();
    assert_eq!(meta.gsd_mm_per_px, Some(GSD_MM_PER_PX));
    let cam = meta.camera.clone().unwrap();
    assert!((cam.height_m * 1000.0 / cam.fx_px - GSD_MM_PER_PX).abs() < 1e-12);
    assert_eq!(
        (cam.cx_px, cam.cy_px),
        (f64::from(W) / 2.0, f64::from(H) / 2.0)
    );

    // World SEPs by (sequence, plant id), from the annotations and the true poses.
    let mut world: BTreeMap<&str, BTreeMap<u64, Vec<[f64; 2]>>> = BTreeMap::new();
    let mut n_plants = 0;
    let mut n_uncertain = 0;
    for seq in ["A-W4", "B-W8", "E-W5"] {
        let sdir = dir.path().join("sequences").join(seq);
        let smeta: SequenceMeta =
            serde_json::from_str(&std::fs::read_to_string(sdir.join("sequence.json")).unwrap())
                .unwrap();
        assert_eq!(smeta.id, seq);
        let week = seq[3..].parse::<u32>().unwrap();
        assert_eq!(smeta.weeks_after_germination, Some(week));
        let poses = read_poses(&sdir.join("poses_true.csv"));
        let recorded = read_poses(&sdir.join("poses.csv"));
        assert_eq!(poses.len(), 4);
        assert_eq!(recorded.len(), 4);
        for (p, q) in poses.iter().zip(&recorded) {
            let err_mm = (p.x_m - q.x_m).hypot(p.y_m - q.y_m) * 1e3;
            assert!(err_mm > 0.0 && err_mm < 40.0, "pose error {err_mm} mm");
        }
        // Consecutive frames overlap along the row by about half a frame.
        for w in poses.windows(2) {
            let step_px = (w[1].x_m - w[0].x_m) * 1e3 / GSD_MM_PER_PX;
            let half = f64::from(W) / 2.0;
            assert!((0.8 * half..1.2 * half).contains(&step_px), "{step_px}");
        }
        for (k, pose) in poses.iter().enumerate() {
            let name = format!("{k:06}");
            for (sub, color) in [
                ("rgb", image::ColorType::Rgb8),
                ("nir", image::ColorType::L8),
            ] {
                let img = image::open(sdir.join(sub).join(format!("{name}.png"))).unwrap();
                assert_eq!((img.width(), img.height()), (W, H));
                assert_eq!(img.color(), color);
            }
            let ann = read_annotation(&sdir.join("annotations").join(format!("{name}.json")));
            assert_eq!(ann.status, FrameStatus::Done);
            assert_eq!((ann.image.width, ann.image.height), (W, H));
            let ids: BTreeSet<u64> = ann.plants.iter().map(|p| p.id).collect();
            assert_eq!(ids.len(), ann.plants.len(), "ids unique in a frame");
            for plant in &ann.plants {
                n_plants += 1;
                n_uncertain += usize::from(plant.uncertain);
                let class = meta.class(&plant.class).unwrap();
                let [x, y] = plant.sep;
                assert!((0.0..f64::from(W)).contains(&x) && (0.0..f64::from(H)).contains(&y));
                match &plant.polygon {
                    Some(poly) => {
                        assert_eq!(plant.class, "grass_weed");
                        assert_eq!(
                            class.geometry,
                            stemmark::dataset::model::GeometryKind::Polygon
                        );
                        let sep = polygon_sep_of(poly).unwrap();
                        assert!((sep.centroid.x - x).abs() < 1e-9);
                        assert!((sep.centroid.y - y).abs() < 1e-9);
                    }
                    None => assert_ne!(plant.class, "grass_weed"),
                }
                world
                    .entry(seq)
                    .or_default()
                    .entry(plant.id)
                    .or_default()
                    .push(ground(pose, &meta, plant.sep));
            }
        }
    }
    assert!(
        n_uncertain * 4 <= n_plants,
        "{n_uncertain} of {n_plants} uncertain"
    );

    // The same plant keeps its world position across frames and across the two runs of field A.
    for plants in world.values() {
        for positions in plants.values() {
            for p in positions {
                assert!((p[0] - positions[0][0]).hypot(p[1] - positions[0][1]) < 1e-9);
            }
        }
    }
    let a = &world["A-W4"];
    let e = &world["E-W5"];
    let shared: Vec<u64> = a.keys().filter(|id| e.contains_key(id)).copied().collect();
    assert!(
        shared.len() >= 3,
        "runs of one field share plants: {shared:?}"
    );
    for id in shared {
        let (p, q) = (a[&id][0], e[&id][0]);
        assert!((p[0] - q[0]).hypot(p[1] - q[1]) < 1e-9, "plant {id} moved");
    }
    // Plants appear in consecutive frames.
    assert!(a.values().any(|positions| positions.len() >= 2));
    // The true landmarks list them at the same place.
    let mut reader =
        csv::Reader::from_path(dir.path().join("sequences/A-W4/landmarks_true.csv")).unwrap();
    let mut listed = 0;
    for r in reader.records() {
        let r = r.unwrap();
        let id: u64 = r[0].parse().unwrap();
        let p: [f64; 2] = [r[2].parse().unwrap(), r[3].parse().unwrap()];
        let q = a[&id][0];
        assert!((p[0] - q[0]).hypot(p[1] - q[1]) < 1e-9);
        listed += 1;
    }
    assert_eq!(listed, a.len());

    // Regenerating into an earlier output is allowed; its sequence folders are replaced.
    let fewer = SynthConfig {
        frames: 2,
        ..config.clone()
    };
    generate(&fewer, dir.path());
    assert!(!dir.path().join("sequences/A-W4/rgb/000003.png").exists());
    assert!(dir.path().join("sequences/A-W4/rgb/000001.png").exists());
}

#[test]
fn refuses_a_folder_with_user_data() {
    let dir = tempfile::tempdir().unwrap();
    let user_file = dir.path().join("notes.txt");
    std::fs::write(&user_file, b"mine").unwrap();
    let err = generate_dataset(&small_config(1), dir.path(), &|_, _| {}).unwrap_err();
    assert!(matches!(err, SynthError::OutputNotEmpty(_)), "{err}");
    assert!(err.to_string().contains(&dir.path().display().to_string()));
    assert_eq!(std::fs::read(&user_file).unwrap(), b"mine");
    assert_eq!(files(dir.path()).len(), 1);

    // A dataset.json of someone else's dataset is user data too.
    std::fs::write(
        dir.path().join("dataset.json"),
        serde_json::to_vec(&DatasetMeta::new("field trial")).unwrap(),
    )
    .unwrap();
    assert!(matches!(
        generate_dataset(&small_config(1), dir.path(), &|_, _| {}),
        Err(SynthError::OutputNotEmpty(_))
    ));
}

#[test]
fn bad_configurations_are_refused() {
    for (change, what) in [
        (
            Box::new(|c: &mut SynthConfig| c.sequences = vec!["A4".into()])
                as Box<dyn Fn(&mut SynthConfig)>,
            "sequence id",
        ),
        (
            Box::new(|c: &mut SynthConfig| c.bit_depth = 12),
            "bit depth",
        ),
        (Box::new(|c: &mut SynthConfig| c.frames = 0), "frames"),
        (
            Box::new(|c: &mut SynthConfig| c.sequences.push("A-W4".into())),
            "twice",
        ),
    ] {
        let mut config = small_config(1);
        change(&mut config);
        let dir = tempfile::tempdir().unwrap();
        let err = generate_dataset(&config, dir.path(), &|_, _| {}).unwrap_err();
        assert!(err.to_string().contains(what), "{err}");
        assert!(files(dir.path()).is_empty(), "nothing written for {what}");
    }
    assert!(matches!(
        render_frame(&small_config(1), "A-W4", 4),
        Err(SynthError::FrameOutOfRange { .. })
    ));
    assert!(matches!(
        render_frame(&small_config(1), "Z-W4", 0),
        Err(SynthError::UnknownSequence(_))
    ));
}

#[test]
fn sixteen_bit_is_the_same_picture() {
    let c8 = small_config(3);
    let c16 = SynthConfig {
        bit_depth: 16,
        ..c8.clone()
    };
    let a = render_frame(&c8, "B-W8", 1).unwrap();
    let b = render_frame(&c16, "B-W8", 1).unwrap();
    assert_eq!(b.max_value(), 65535);
    assert_eq!(a.annotation, b.annotation);
    let worst = a
        .rgb
        .iter()
        .chain(&a.nir)
        .zip(b.rgb.iter().chain(&b.nir))
        .map(|(&x, &y)| (f64::from(x) - f64::from(y) / 257.0).abs())
        .fold(0.0, f64::max);
    assert!(worst <= 0.51, "{worst}");
    assert!(
        b.rgb.iter().any(|&v| v % 257 != 0),
        "16-bit has finer steps"
    );
}

/// The generated frames keep near the figures of real early-season frames (DESIGN §5).
#[test]
fn early_season_statistics_near_real_frames() {
    let config = SynthConfig {
        frames: 3,
        ..SynthConfig::default()
    };
    let stats: Vec<_> = (0..3)
        .map(|k| frame_statistics(&render_frame(&config, "A-W4", k).unwrap()))
        .collect();
    let m = median_statistics(&stats);
    let within = |name: &str, value: f64, lo: f64, hi: f64| {
        assert!(
            (lo..=hi).contains(&value),
            "{name} = {value}, expected {lo} to {hi}"
        );
    };
    within("soil red", m.soil.red_mean, 61.0, 81.0);
    within("soil red std", m.soil.red_std, 14.0, 30.0);
    within("soil NIR", m.soil.nir_mean, 64.0, 84.0);
    within("soil NDVI", m.soil.ndvi_mean, -0.02, 0.08);
    within("vegetation red", m.vegetation.red_mean, 40.0, 60.0);
    within("vegetation red std", m.vegetation.red_std, 7.0, 20.0);
    within("vegetation NIR", m.vegetation.nir_mean, 114.0, 154.0);
    within("vegetation NDVI", m.vegetation.ndvi_mean, 0.35, 0.55);
    within("vegetation cover", m.vegetation_fraction, 0.03, 0.13);
    let areas = &m.plant_areas_px2;
    assert!(!areas.is_empty());
    let median_area = areas[areas.len() / 2] as f64;
    within("median plant area", median_area, 3_000.0, 75_000.0);
}
