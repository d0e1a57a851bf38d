//! Writing a generated dataset in the project's format (DESIGN §3), never over user data.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc;

use image::{ExtendedColorType, ImageEncoder, codecs::png::PngEncoder};
use rayon::prelude::*;
use serde_json::{Value, json};

use super::plan::{SequencePlan, plan_all};
use super::render::{RenderedFrame, render_planned};
use super::trajectory::{Pose, PoseErrors, YAW_ERROR_SIGMA_RAD, pose_error_variance_m2};
use super::{CAMERA_HEIGHT_M, GENERATOR_NAME, GSD_MM_PER_PX, SynthConfig, SynthError, camera_for};
use crate::dataset::io::{write_atomic, write_json_atomic};
use crate::dataset::model::{DatasetMeta, Extra, SCHEMA_VERSION, SequenceMeta};

/// What [`generate_dataset`] wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GenerateSummary {
    pub sequences: usize,
    pub frames: usize,
    /// Annotated plants summed over frames (a plant seen in three frames counts three times).
    pub plants: usize,
    /// Of those, the ones marked uncertain.
    pub uncertain: usize,
    /// Distinct plants annotated in at least one frame, summed over sequences.
    pub distinct_plants: usize,
}

/// The name of frame `k`: `000000`, `000001`, …
pub fn frame_name(k: usize) -> String {
    format!("{k:06}")
}

fn io_err<'a>(
    action: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> SynthError + 'a {
    move |source| SynthError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// The sequences an earlier synthetic dataset in `out` lists, or `None` if `out/dataset.json` is
/// absent, unreadable or not written by this generator.
fn earlier_output(out: &Path) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(out.join("dataset.json")).ok()?;
    let meta: DatasetMeta = serde_json::from_str(&text).ok()?;
    let generator = meta.extra.get("generator")?;
    if generator.get("name")?.as_str()? != GENERATOR_NAME {
        return None;
    }
    let list = generator.get("sequences")?.as_array()?;
    Some(
        list.iter()
            .filter_map(Value::as_str)
            .map(str::to_owned)
            .collect(),
    )
}

/// Makes `out` ready: created if missing; if not empty, it must be an earlier output of this
/// generator, whose listed sequence folders are removed (nothing else is touched).
fn prepare_output(out: &Path) -> Result<(), SynthError> {
    if !out.exists() {
        return std::fs::create_dir_all(out).map_err(io_err("create the output folder", out));
    }
    let mut entries = std::fs::read_dir(out).map_err(io_err("read the output folder", out))?;
    if entries.next().is_none() {
        return Ok(());
    }
    let Some(sequences) = earlier_output(out) else {
        return Err(SynthError::OutputNotEmpty(out.to_path_buf()));
    };
    for id in sequences {
        // Only names this generator can have written: letters, digits, '-' and '_'.
        if id.is_empty()
            || !id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            continue;
        }
        let dir = out.join("sequences").join(&id);
        if dir.is_dir() {
            std::fs::remove_dir_all(&dir).map_err(io_err("remove an earlier sequence", &dir))?;
        }
    }
    Ok(())
}

fn create_dir(path: &Path) -> Result<(), SynthError> {
    std::fs::create_dir_all(path).map_err(io_err("create a folder", path))
}

fn dataset_meta(config: &SynthConfig) -> DatasetMeta {
    let mut meta = DatasetMeta::new(&config.name);
    meta.gsd_mm_per_px = Some(GSD_MM_PER_PX);
    meta.camera = Some(camera_for(config));
    meta.extra.insert(
        "generator".into(),
        json!({
            "name": GENERATOR_NAME,
            "version": 1,
            "seed": config.seed,
            "sequences": config.sequences,
            "fields": config.fields,
            "weeds_per_m2": config.weeds_per_m2,
            "frames": config.frames,
            "bit_depth": config.bit_depth,
            "width": config.width,
            "height": config.height,
            "overlap": config.overlap,
            "camera_height_m": CAMERA_HEIGHT_M,
        }),
    );
    meta
}

/// Germination of every synthetic field; a sequence of week w was recorded 7·w days later.
const GERMINATION: (i32, u32, u32) = (2016, 4, 4);

/// The ISO date `days` after `(year, month, day)`.
fn date_after((mut y, mut m, mut d): (i32, u32, u32), days: u32) -> String {
    let month_len = |y: i32, m: u32| match m {
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    };
    for _ in 0..days {
        d += 1;
        if d > month_len(y, m) {
            d = 1;
            m += 1;
            if m > 12 {
                m = 1;
                y += 1;
            }
        }
    }
    format!("{y:04}-{m:02}-{d:02}")
}

fn sequence_meta(plan: &SequencePlan, runs_of_field: usize) -> SequenceMeta {
    let mut extra = Extra::new();
    extra.insert(
        "synthetic".into(),
        json!({
            "run": plan.run,
            "runs_of_field": runs_of_field,
            "poses": "poses.csv",
            "poses_true": "poses_true.csv",
            "pose_errors": plan.pose_errors,
            "landmarks_true": "landmarks_true.csv",
        }),
    );
    SequenceMeta {
        schema_version: SCHEMA_VERSION,
        id: plan.id.clone(),
        weeks_after_germination: Some(plan.week),
        date: Some(date_after(GERMINATION, 7 * plan.week)),
        field: Some(plan.field_name.clone()),
        notes: Some(format!(
            "Synthetic run {} of field {}, {} weeks after germination. poses.csv holds the \
             recorded (noisy) poses, their errors {}, with the error model's covariance; \
             poses_true.csv the poses the frames were rendered from.",
            plan.run,
            plan.field_name,
            plan.week,
            match plan.pose_errors {
                PoseErrors::Independent => "independent from frame to frame",
                PoseErrors::Correlated => "correlated along the run (GNSS fused with odometry)",
            }
        )),
        extra,
    }
}

/// `poses.csv` or `poses_true.csv`. The recorded poses carry the error model's covariance
/// (`cov_*` columns: the position error's, isotropic, and the heading's variance), as a GNSS
/// receiver or a fusion filter states its own; the true poses have none.
fn poses_csv(poses: &[Pose], path: &Path, with_covariance: bool) -> Result<Vec<u8>, SynthError> {
    let csv_err = |source| SynthError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["frame", "x_m", "y_m", "yaw_rad"];
    if with_covariance {
        header.extend(["cov_xx_m2", "cov_xy_m2", "cov_yy_m2", "cov_yaw_rad2"]);
    }
    w.write_record(&header).map_err(csv_err)?;
    let var = pose_error_variance_m2().to_string();
    let yaw_var = YAW_ERROR_SIGMA_RAD.powi(2).to_string();
    for (k, p) in poses.iter().enumerate() {
        let mut row = vec![
            frame_name(k),
            p.x_m.to_string(),
            p.y_m.to_string(),
            p.yaw_rad.to_string(),
        ];
        if with_covariance {
            row.extend([var.clone(), "0".to_owned(), var.clone(), yaw_var.clone()]);
        }
        w.write_record(&row).map_err(csv_err)?;
    }
    w.into_inner().map_err(|e| SynthError::Io {
        action: "write the CSV file",
        path: path.to_path_buf(),
        source: e.into_error(),
    })
}

fn encode_png(
    samples: &[u16],
    width: u32,
    height: u32,
    bit_depth: u8,
    color: bool,
    path: &Path,
) -> Result<Vec<u8>, SynthError> {
    let mut bytes = Vec::new();
    let encoder = PngEncoder::new(&mut bytes);
    let result = if bit_depth == 16 {
        let raw: Vec<u8> = samples.iter().flat_map(|s| s.to_ne_bytes()).collect();
        let ty = if color {
            ExtendedColorType::Rgb16
        } else {
            ExtendedColorType::L16
        };
        encoder.write_image(&raw, width, height, ty)
    } else {
        let raw: Vec<u8> = samples.iter().map(|&s| s.min(255) as u8).collect();
        let ty = if color {
            ExtendedColorType::Rgb8
        } else {
            ExtendedColorType::L8
        };
        encoder.write_image(&raw, width, height, ty)
    };
    result.map_err(|source| SynthError::Png {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(bytes)
}

/// Writes one frame's images and annotation into `seq_dir`.
fn write_frame(frame: &RenderedFrame, seq_dir: &Path, k: usize) -> Result<(), SynthError> {
    let name = frame_name(k);
    let rgb_path = seq_dir.join("rgb").join(format!("{name}.png"));
    let bytes = encode_png(
        &frame.rgb,
        frame.width,
        frame.height,
        frame.bit_depth,
        true,
        &rgb_path,
    )?;
    write_atomic(&rgb_path, &bytes).map_err(io_err("write the image", &rgb_path))?;
    let nir_path = seq_dir.join("nir").join(format!("{name}.png"));
    let bytes = encode_png(
        &frame.nir,
        frame.width,
        frame.height,
        frame.bit_depth,
        false,
        &nir_path,
    )?;
    write_atomic(&nir_path, &bytes).map_err(io_err("write the image", &nir_path))?;
    let ann_path = seq_dir.join("annotations").join(format!("{name}.json"));
    write_json_atomic(&ann_path, &frame.annotation)
        .map_err(io_err("write the annotation", &ann_path))?;
    Ok(())
}

/// What one frame contributes to the summary and to `landmarks_true.csv`.
struct FrameResult {
    sequence: usize,
    plants: Vec<(u64, bool)>,
}

/// Generates the dataset `config` describes into `out` (DESIGN §3 layout): `dataset.json`, and per
/// sequence `sequence.json`, `rgb/`, `nir/`, `annotations/`, `poses.csv` (recorded, noisy),
/// `poses_true.csv` (rendered from) and `landmarks_true.csv` (world SEPs of the plants the
/// sequence annotates).
///
/// `out` may be missing, empty, or an earlier output of this generator (its sequence folders are
/// replaced); any other non-empty folder is refused with [`SynthError::OutputNotEmpty`] and left
/// untouched. Frames are rendered in parallel; `progress(done, total)` is called on the calling
/// thread after each frame is written. The bytes written depend on `config` only.
pub fn generate_dataset(
    config: &SynthConfig,
    out: &Path,
    progress: &dyn Fn(usize, usize),
) -> Result<GenerateSummary, SynthError> {
    let plans = plan_all(config)?;
    prepare_output(out)?;
    write_json_atomic(&out.join("dataset.json"), &dataset_meta(config)).map_err(io_err(
        "write the dataset description",
        &out.join("dataset.json"),
    ))?;

    let mut runs_of_field: BTreeMap<&str, usize> = BTreeMap::new();
    for plan in &plans {
        *runs_of_field.entry(plan.field_name.as_str()).or_insert(0) += 1;
    }
    let mut seq_dirs: Vec<PathBuf> = Vec::new();
    for plan in &plans {
        let dir = out.join("sequences").join(&plan.id);
        for sub in ["rgb", "nir", "annotations"] {
            create_dir(&dir.join(sub))?;
        }
        let runs = runs_of_field
            .get(plan.field_name.as_str())
            .copied()
            .unwrap_or(1);
        let path = dir.join("sequence.json");
        write_json_atomic(&path, &sequence_meta(plan, runs))
            .map_err(io_err("write the sequence description", &path))?;
        for (file, poses, with_covariance) in [
            ("poses.csv", &plan.poses_recorded, true),
            ("poses_true.csv", &plan.poses_true, false),
        ] {
            let path = dir.join(file);
            let bytes = poses_csv(poses, &path, with_covariance)?;
            write_atomic(&path, &bytes).map_err(io_err("write the poses", &path))?;
        }
        seq_dirs.push(dir);
    }

    let jobs: Vec<(usize, usize)> = (0..plans.len())
        .flat_map(|s| (0..config.frames).map(move |k| (s, k)))
        .collect();
    let total = jobs.len();
    let (tx, rx) = mpsc::channel::<()>();
    let results: Result<Vec<FrameResult>, SynthError> = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            jobs.par_iter()
                .map_with(tx, |tx, &(s, k)| {
                    let (Some(plan), Some(dir)) = (plans.get(s), seq_dirs.get(s)) else {
                        return Err(SynthError::Config("internal: job out of range".into()));
                    };
                    let frame = render_planned(plan, k);
                    write_frame(&frame, dir, k)?;
                    // The receiver lives until the workers are done; a failed send only means
                    // nobody is listening for progress any more.
                    let _ = tx.send(());
                    Ok(FrameResult {
                        sequence: s,
                        plants: frame
                            .annotation
                            .plants
                            .iter()
                            .map(|p| (p.id, p.uncertain))
                            .collect(),
                    })
                })
                .collect::<Result<Vec<_>, _>>()
        });
        let mut done = 0;
        for () in rx {
            done += 1;
            progress(done, total);
        }
        worker
            .join()
            .unwrap_or_else(|_| Err(SynthError::Config("a frame worker panicked".into())))
    });
    let results = results?;

    let mut summary = GenerateSummary {
        sequences: plans.len(),
        frames: total,
        ..GenerateSummary::default()
    };
    let mut seen: Vec<std::collections::BTreeSet<u64>> = vec![Default::default(); plans.len()];
    for r in &results {
        summary.plants += r.plants.len();
        summary.uncertain += r.plants.iter().filter(|p| p.1).count();
        if let Some(set) = seen.get_mut(r.sequence) {
            set.extend(r.plants.iter().map(|p| p.0));
        }
    }
    for ((plan, dir), ids) in plans.iter().zip(&seq_dirs).zip(&seen) {
        summary.distinct_plants += ids.len();
        let path = dir.join("landmarks_true.csv");
        let csv_err = |source| SynthError::Csv {
            path: path.clone(),
            source,
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(["plant_id", "class", "x_m", "y_m"])
            .map_err(csv_err)?;
        for plant in plan
            .world
            .field
            .plants
            .iter()
            .filter(|p| ids.contains(&p.id))
        {
            w.write_record([
                plant.id.to_string(),
                plant.species.class_name().to_owned(),
                (plant.sep_mm[0] * 1e-3).to_string(),
                (plant.sep_mm[1] * 1e-3).to_string(),
            ])
            .map_err(csv_err)?;
        }
        let bytes = w.into_inner().map_err(|e| SynthError::Io {
            action: "write the CSV file",
            path: path.clone(),
            source: e.into_error(),
        })?;
        write_atomic(&path, &bytes).map_err(io_err("write the true landmarks", &path))?;
    }
    Ok(summary)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(date_after((2016, 4, 4), 0), "2016-04-04");
        assert_eq!(date_after((2016, 4, 4), 28), "2016-05-02");
        assert_eq!(date_after((2016, 2, 28), 1), "2016-02-29");
        assert_eq!(date_after((2015, 12, 31), 1), "2016-01-01");
    }
}
