//! `stemmark landmarks` (a sequence's SEPs to a metric map) and `stemmark compare-maps`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

use super::{Ui, finish_output_dir, prepare_output_dir};
use crate::dataset::frame_image::read_png_size;
use crate::dataset::poses::{POSES_FILE, read_poses};
use crate::dataset::{Dataset, Layout};
use crate::landmarks::io::MAP_JSON;
use crate::landmarks::map::{DEFAULT_GATE_PROBABILITY, DEFAULT_SEP_SIGMA_M, MapSource};
use crate::landmarks::merge::MergeMethod;
use crate::landmarks::sequence::{seps_of_annotation, seps_of_predictions, sequence_map};
use crate::landmarks::{
    BuildOptions, DEFAULT_MATCH_RADIUS_MM, DEFAULT_MERGE_RADIUS_MM, FrameInput, check_comparable,
    compare_maps, read_map, write_map_files, write_report,
};

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("seps").required(true).args(["pred", "annotations"])))]
pub struct LandmarksArgs {
    /// The dataset folder (with camera poses: sequences/<seq>/poses.csv and a camera block)
    pub dataset: PathBuf,
    /// The sequence to map (A-W4 and A_W4 both work)
    #[arg(long)]
    pub sequence: String,
    /// Use the SEPs of this predictions folder (from `stemmark predict` or `detect`)
    #[arg(long)]
    pub pred: Option<PathBuf>,
    /// Use the annotated SEPs instead
    #[arg(long)]
    pub annotations: bool,
    /// How SEPs of different frames become one plant: `gated` (a Mahalanobis gate on the poses'
    /// covariances, at most one SEP of a frame per plant) or `paper` (the paper's: within the
    /// merge radius, chained)
    #[arg(long, value_enum, default_value_t = MergeMethod::Gated)]
    pub merge: MergeMethod,
    /// `paper`: SEPs of different frames closer than this are one plant, mm (the GNSS 95 % error)
    #[arg(long, default_value_t = DEFAULT_MERGE_RADIUS_MM)]
    pub merge_radius_mm: f64,
    /// `gated`: the gate's probability (the χ² quantile, two degrees of freedom, it stands for)
    #[arg(long, default_value_t = DEFAULT_GATE_PROBABILITY)]
    pub gate: f64,
    /// `gated`: the 95 % position error of poses whose poses.csv row has no covariance, mm (the
    /// GNSS's stated error)
    #[arg(long, default_value_t = DEFAULT_MERGE_RADIUS_MM)]
    pub pose_error_mm: f64,
    /// `gated`: a SEP's own localisation error on the ground, σ a axis, mm
    #[arg(long, default_value_t = DEFAULT_SEP_SIGMA_M * 1e3)]
    pub sep_sigma_mm: f64,
    /// Leave out detections scored below this (default with --pred: the model's cut-off, from
    /// its card, that `stemmark predict` recorded in the folder)
    #[arg(long)]
    pub min_score: Option<f64>,
    /// Output folder: map.json, map.csv, map.geojson
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct CompareMapsArgs {
    /// The reference map (map.json, its folder, or a CSV such as landmarks_true.csv)
    pub map_a: PathBuf,
    /// The map to score against it
    pub map_b: PathBuf,
    /// Landmarks at most this far apart may match, mm (the paper's 3σ range)
    #[arg(long, default_value_t = DEFAULT_MATCH_RADIUS_MM)]
    pub match_radius_mm: f64,
    /// Output folder: report.json, report.csv, maps.png/.svg, error_cdf.png/.svg
    #[arg(long)]
    pub out: PathBuf,
}

pub fn landmarks(args: &LandmarksArgs, ui: &Ui) -> Result<()> {
    if !(args.merge_radius_mm.is_finite() && args.merge_radius_mm >= 0.0) {
        bail!(
            "--merge-radius-mm must be a number of millimetres ≥ 0, not {}",
            args.merge_radius_mm
        );
    }
    if !(args.gate > 0.0 && args.gate < 1.0) {
        bail!(
            "--gate must be a probability between 0 and 1 (e.g. 0.9999), not {}",
            args.gate
        );
    }
    for (flag, value) in [
        ("--pose-error-mm", args.pose_error_mm),
        ("--sep-sigma-mm", args.sep_sigma_mm),
    ] {
        if !(value.is_finite() && value > 0.0) {
            bail!("{flag} must be a number of millimetres > 0, not {value}");
        }
    }
    if let Some(s) = args.min_score
        && !s.is_finite()
    {
        bail!("--min-score must be a finite number, not {s}");
    }
    let dataset = Dataset::open(&args.dataset)
        .with_context(|| format!("cannot open the dataset {}", args.dataset.display()))?;
    if dataset.layout == Layout::PlantCentroids {
        bail!(
            "the plantcentroids layout has no camera poses, so no landmark map can be built from \
             it; convert it to a native dataset and add sequences/<seq>/{POSES_FILE} and a camera \
             block in dataset.json: {}",
            args.dataset.display()
        );
    }
    let Some(camera) = dataset.meta.camera.clone() else {
        bail!(
            "dataset.json has no camera block (height_m, fx_px, fy_px, cx_px, cy_px), which \
             georeferencing needs: {}",
            dataset.root.join("dataset.json").display()
        );
    };
    let camera_problems = crate::dataset::check_camera(&camera);
    if !camera_problems.is_empty() {
        return Err(crate::dataset::DatasetError::Invalid {
            path: dataset.root.join("dataset.json"),
            violations: crate::dataset::error::Violations(camera_problems),
        })
        .context("the camera block cannot georeference");
    }
    let Some(sequence) = dataset.sequence(&args.sequence) else {
        bail!(
            "the dataset has no sequence {} (it has {})",
            args.sequence,
            dataset.sequence_ids()
        );
    };
    let poses_path = sequence.dir.join(POSES_FILE);
    if !poses_path.is_file() {
        bail!(
            "sequence {} has no camera poses: {}",
            sequence.id(),
            poses_path.display()
        );
    }
    let poses = read_poses(&poses_path)?;
    let index = match &args.pred {
        Some(dir) => Some(
            crate::predictions::load_index(&dataset, dir)
                .with_context(|| format!("cannot read the predictions in {}", dir.display()))?
                .0,
        ),
        None => None,
    };
    let mut frames = Vec::with_capacity(sequence.frames.len());
    for frame in &sequence.frames {
        let pose = poses.get(&frame.name).copied();
        let (seps, size) = match &index {
            Some(index) => {
                let key = (sequence.meta.id.clone(), frame.name.clone());
                let seps = index.get(&key).map(|p| seps_of_predictions(&p.seps));
                let size = read_png_size(&frame.rgb, "RGB image")
                    .ok()
                    .map(|s| (s.width, s.height));
                (seps, size)
            }
            None => {
                let ann = dataset.load_annotation(sequence, frame)?;
                let seps = seps_of_annotation(&ann);
                (Some(seps), Some((ann.image.width, ann.image.height)))
            }
        };
        frames.push(FrameInput {
            name: frame.name.clone(),
            pose,
            size,
            seps,
        });
    }
    // The cut-off: --min-score, else the model's (its card's, recorded by predict).
    let (min_score, min_score_from) = match (args.min_score, &args.pred) {
        (Some(s), _) => (Some(s), Some("--min-score".to_owned())),
        (None, Some(dir)) => match crate::predictions::model_cut_off(dir) {
            Some(c) => (Some(c.score), Some(c.from)),
            None => (None, None),
        },
        (None, None) => (None, None),
    };
    if args.pred.is_some() {
        match (&min_score, &min_score_from) {
            (Some(s), Some(from)) if from == "--min-score" => {
                ui.say(format!("minimum score {s} (--min-score)"));
            }
            (Some(s), Some(from)) => {
                ui.say(format!(
                    "minimum score {s}: the model's cut-off, from {from}"
                ));
            }
            _ => ui.say(
                "no minimum score: the predictions folder names no model cut-off (a model \
                 without a card, or `stemmark detect`); every detection is mapped, pass \
                 --min-score to leave the weak ones out",
            ),
        }
    }
    let options = BuildOptions {
        method: args.merge,
        merge_radius_m: args.merge_radius_mm * 1e-3,
        gate_probability: args.gate,
        assumed_error_p95_m: args.pose_error_mm * 1e-3,
        sep_sigma_m: args.sep_sigma_mm * 1e-3,
        min_score,
    };
    let source = MapSource {
        kind: if args.pred.is_some() {
            "predictions"
        } else {
            "annotations"
        }
        .to_owned(),
        path: args.pred.as_ref().map(|p| p.display().to_string()),
    };
    let mut map = sequence_map(&dataset, sequence, &camera, frames, &options, source);
    map.min_score_from = min_score_from;
    prepare_output_dir(&args.out, MAP_JSON, "landmarks")?;
    write_map_files(&args.out, &map)?;
    finish_output_dir(&args.out, "landmarks")?;
    let f = &map.frames;
    let uncertain = map.landmarks.iter().filter(|l| l.uncertain).count();
    ui.say(format!(
        "{}: {} landmarks ({} uncertain) from {} of {} frames; {} frames without a pose and {} \
         without SEPs skipped; written to {}",
        map.sequence,
        map.landmarks.len(),
        uncertain,
        f.used,
        f.total,
        f.without_pose,
        f.without_seps,
        args.out.display()
    ));
    if f.without_pose > 0 {
        tracing::warn!(
            "{} frame(s) of {} have no pose in {} and were skipped",
            f.without_pose,
            map.sequence,
            poses_path.display()
        );
    }
    Ok(())
}

pub fn compare(args: &CompareMapsArgs, ui: &Ui) -> Result<()> {
    if !(args.match_radius_mm.is_finite() && args.match_radius_mm > 0.0) {
        bail!(
            "--match-radius-mm must be a number of millimetres > 0, not {}",
            args.match_radius_mm
        );
    }
    let a = read_map(&args.map_a)?;
    let b = read_map(&args.map_b)?;
    check_comparable(&a, &args.map_a, &b, &args.map_b)?;
    let c = compare_maps(&a.landmarks, &b.landmarks, args.match_radius_mm * 1e-3);
    prepare_output_dir(&args.out, "report.json", "compare-maps")?;
    write_report(&args.out, &a, &args.map_a, &b, &args.map_b, &c)?;
    finish_output_dir(&args.out, "compare-maps")?;
    ui.say(format!(
        "{} matches within {} mm; recall {:.1} %, precision {:.1} %; error mean {:.2} mm \
         (x {:.2} ± {:.2} mm, y {:.2} ± {:.2} mm; weighted by observations {:.2} mm); {} + {} \
         outliers; report in {}",
        c.matches.len(),
        args.match_radius_mm,
        100.0 * c.recall,
        100.0 * c.precision,
        c.errors.distance_mm.mean,
        c.errors.x_mm.mean,
        c.errors.x_mm.std,
        c.errors.y_mm.mean,
        c.errors.y_mm.std,
        c.weighted_errors.distance_mm.mean,
        c.outliers_a.len(),
        c.outliers_b.len(),
        args.out.display()
    ));
    Ok(())
}
