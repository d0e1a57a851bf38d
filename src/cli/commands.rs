//! The subcommands' bodies: each loads what it needs, calls the core, writes its outputs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::ParallelProgressIterator;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{DemoArgs, SynthArgs, Ui, ValidateArgs, finish_output_dir, prepare_output_dir};
use crate::dataset::io::write_json_atomic;
use crate::dataset::{
    Dataset, FrameAnnotation, FrameStatus, Predictions, SCHEMA_VERSION, Sequence,
};
use crate::detection::Detection;
use crate::evaluation::{Distance, FrameInput};
use crate::predictions::{DETECT_MARKER, files_with_extension};
use crate::report::{ReportInput, SequenceInput};

/// Marker files that make an output folder recognisable as ours, so a rerun may overwrite it.
const GT_MARKER: &str = "gt.json";
const REPORT_MARKER: &str = "report.json";

#[derive(Debug, Args)]
pub struct GtArgs {
    /// The dataset folder
    pub dataset: PathBuf,
    /// Sigma of the Gaussian, in pixels of the output map (default: the dataset's)
    #[arg(long)]
    pub sigma: Option<f64>,
    /// Downsampling factor from the full-resolution frame to the map (default: the dataset's)
    #[arg(long)]
    pub downsample: Option<u32>,
    /// Only these sequences (repeat or comma-separate; A-W4 and A_W4 both work)
    #[arg(long, value_delimiter = ',')]
    pub sequence: Vec<String>,
    /// Include frames whose status is not done or reviewed
    #[arg(long)]
    pub all_frames: bool,
    /// Also write a false-colour PNG preview beside each map
    #[arg(long)]
    pub preview: bool,
    /// Output folder: <sequence>/<frame>.npy
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct DetectArgs {
    /// Likelihood maps (.npy, float32 (H, W)), or folders searched for them (e.g. a `gt` output).
    /// A map's sequence is its folder's name, its frame the file name.
    #[arg(required = true)]
    pub maps: Vec<PathBuf>,
    /// Downsampling factor of the maps (default: read from the gt.json of a `gt` output, else 2)
    #[arg(long)]
    pub downsample: Option<f64>,
    /// Output folder: <sequence>/<frame>.json
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The dataset folder with the annotations
    pub dataset: PathBuf,
    /// The predictions folder (as `stemmark detect` writes it)
    pub predictions: PathBuf,
    /// PR-curve thresholds: a bare number is full-resolution pixels, `3.6mm` millimetres
    /// (default: 3.6mm,7.2mm,10.8mm with a ground sampling distance, else 12,24,36)
    #[arg(long, value_delimiter = ',')]
    pub thresholds: Option<Vec<Distance>>,
    /// Threshold of the summary table (default: 12mm, or 40 px without a ground sampling distance)
    #[arg(long)]
    pub table_threshold: Option<Distance>,
    /// Only these sequences (repeat or comma-separate)
    #[arg(long, value_delimiter = ',')]
    pub sequence: Vec<String>,
    /// Include frames whose status is not done or reviewed
    #[arg(long)]
    pub all_frames: bool,
    /// Keep only detections scored at or above this, as review mode's score cut-off does
    /// (the counts then match its panel; the curves and AP cover the kept detections)
    #[arg(long)]
    pub cut_off: Option<f64>,
    /// Report folder: report.json, report.csv, pr_curves.png, pr_curves.svg
    #[arg(long)]
    pub out: PathBuf,
}

/// What `gt` writes beside its maps, so that `detect` knows their scale.
#[derive(Debug, Serialize, Deserialize)]
struct GtManifest {
    kind: String,
    sigma_px: f64,
    downsample: u32,
    frames: usize,
}

pub fn validate(args: &ValidateArgs, ui: &Ui) -> Result<ExitCode> {
    let report = crate::dataset::validate_dataset(&args.dataset);
    for problem in &report.problems {
        super::print_line(problem);
    }
    for warning in &report.warnings {
        eprintln!("warning: {warning}");
    }
    if report.problems.is_empty() {
        let warned = match report.warnings.len() {
            0 => String::new(),
            n => format!(" ({n} warning{})", if n == 1 { "" } else { "s" }),
        };
        ui.say(format!(
            "{}: no problems found{warned}",
            args.dataset.display()
        ));
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "{} problem(s) found in {}",
            report.problems.len(),
            args.dataset.display()
        );
        Ok(ExitCode::from(1))
    }
}

pub fn synth(args: &SynthArgs, ui: &Ui) -> Result<()> {
    let mut config = crate::synthetic::SynthConfig {
        seed: args.seed,
        ..Default::default()
    };
    if let Some(sequences) = &args.sequences {
        config.sequences = sequences.clone();
        config
            .fields
            .retain(|seq, _| sequences.iter().any(|s| s == seq));
    }
    for pair in &args.fields {
        let Some((seq, field)) = pair.split_once('=') else {
            bail!("--field takes SEQ=FIELD (e.g. E-W5=A), not {pair:?}");
        };
        config
            .fields
            .insert(seq.trim().to_owned(), field.trim().to_owned());
    }
    if let Some(frames) = args.frames {
        config.frames = frames;
    }
    if let Some(depth) = &args.bit_depth {
        config.bit_depth = if depth == "16" { 16 } else { 8 };
    }
    if args.pose_errors == "correlated" {
        config.pose_errors = crate::synthetic::PoseErrors::Correlated;
    }
    let total = config.sequences.len() * config.frames;
    let bar = ui.progress(total, "synth");
    let summary = crate::synthetic::generate_dataset(&config, &args.out, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| format!("cannot generate a dataset in {}", args.out.display()))?;
    bar.finish_and_clear();
    ui.say(format!(
        "wrote {} sequences, {} frames, {} annotated plants ({} distinct, {} uncertain) to {}",
        summary.sequences,
        summary.frames,
        summary.plants,
        summary.distinct_plants,
        summary.uncertain,
        args.out.display()
    ));
    Ok(())
}

/// The sequences named on the command line (all when none), refusing unknown names.
pub(super) fn select_sequences<'a>(
    dataset: &'a Dataset,
    names: &[String],
) -> Result<Vec<&'a Sequence>> {
    if names.is_empty() {
        return Ok(dataset.sequences.iter().collect());
    }
    names
        .iter()
        .map(|name| {
            dataset.sequence(name).with_context(|| {
                let known: Vec<&str> = dataset
                    .sequences
                    .iter()
                    .map(|s| s.meta.id.as_str())
                    .collect();
                format!(
                    "no sequence {name} in {} (it has {})",
                    dataset.root.display(),
                    known.join(", ")
                )
            })
        })
        .collect()
}

fn counts_as_annotated(status: FrameStatus, all_frames: bool) -> bool {
    all_frames || status.is_annotated()
}

/// Loads every frame's annotation of the given sequences, in parallel, in frame order.
fn load_annotations<'a>(
    dataset: &'a Dataset,
    sequences: &[&'a Sequence],
    ui: &Ui,
) -> Result<Vec<(&'a Sequence, usize, FrameAnnotation)>> {
    let work: Vec<(&Sequence, usize)> = sequences
        .iter()
        .flat_map(|seq| (0..seq.frames.len()).map(move |i| (*seq, i)))
        .collect();
    let bar = ui.progress(work.len(), "annotations");
    let loaded: Vec<_> = work
        .par_iter()
        .progress_with(bar.clone())
        .map(|&(seq, i)| {
            let frame = &seq.frames[i];
            dataset
                .load_annotation(seq, frame)
                .map(|ann| (seq, i, ann))
                .map_err(anyhow::Error::from)
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    Ok(loaded)
}

pub fn gt(args: &GtArgs, ui: &Ui) -> Result<usize> {
    let dataset = Dataset::open(&args.dataset)?;
    let sigma_px = args.sigma.unwrap_or(dataset.meta.default_sigma_px);
    let downsample = args.downsample.unwrap_or(dataset.meta.network_downsample);
    if !(sigma_px.is_finite() && sigma_px > 0.0) {
        bail!("--sigma must be a positive number of pixels, not {sigma_px}");
    }
    if downsample == 0 {
        bail!("--downsample must be at least 1");
    }
    let sequences = select_sequences(&dataset, &args.sequence)?;
    let annotations = load_annotations(&dataset, &sequences, ui)?;
    let selected: Vec<_> = annotations
        .iter()
        .filter(|(_, _, ann)| counts_as_annotated(ann.status, args.all_frames))
        .collect();
    if selected.is_empty() {
        bail!(
            "no frame of {} is done or reviewed; pass --all-frames to render the others",
            args.dataset.display()
        );
    }
    prepare_output_dir(&args.out, GT_MARKER, "gt")?;
    let bar = ui.progress(selected.len(), "gt");
    selected
        .par_iter()
        .progress_with(bar.clone())
        .try_for_each(|(seq, i, ann)| -> Result<()> {
            let frame = &seq.frames[*i];
            let map = crate::ground_truth::render_downsampled(
                ann.image.width,
                ann.image.height,
                &ann.certain_seps(),
                sigma_px,
                downsample,
            )
            .with_context(|| format!("cannot render {} {}", seq.meta.id, frame.name))?;
            let dir = args.out.join(&seq.meta.id);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            crate::map_io::write_map(&dir.join(format!("{}.npy", frame.name)), &map)?;
            if args.preview {
                crate::map_io::write_preview_png(&dir.join(format!("{}.png", frame.name)), &map)?;
            }
            Ok(())
        })?;
    bar.finish_and_clear();
    let manifest = GtManifest {
        kind: "stemmark-gt".to_owned(),
        sigma_px,
        downsample,
        frames: selected.len(),
    };
    let marker = args.out.join(GT_MARKER);
    write_json_atomic(&marker, &manifest)
        .with_context(|| format!("cannot write {}", marker.display()))?;
    finish_output_dir(&args.out, "gt")?;
    let skipped = annotations.len() - selected.len();
    ui.say(format!(
        "wrote {} ground-truth maps (sigma {sigma_px} px at 1/{downsample} resolution) to {}{}",
        selected.len(),
        args.out.display(),
        if skipped > 0 {
            format!("; skipped {skipped} frames not done (--all-frames includes them)")
        } else {
            String::new()
        }
    ));
    Ok(selected.len())
}

/// Every `.npy` under the given paths, sorted, each once.
fn collect_maps(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut maps = Vec::new();
    for path in paths {
        if path.is_dir() {
            files_with_extension(path, "npy", &[], &mut maps)?;
        } else if path.is_file() {
            maps.push(path.clone());
        } else {
            bail!("no such map file or folder: {}", path.display());
        }
    }
    maps.sort();
    maps.dedup();
    if maps.is_empty() {
        bail!("no .npy maps found in the given paths");
    }
    Ok(maps)
}

/// Sequence and frame of a map: its folder's name and its file stem.
fn map_identity(path: &Path) -> Result<(String, String)> {
    let frame = path.file_stem().and_then(|s| s.to_str());
    let sequence = path
        .parent()
        .and_then(Path::file_name)
        .and_then(|s| s.to_str());
    match (sequence, frame) {
        (Some(sequence), Some(frame)) => Ok((sequence.to_owned(), frame.to_owned())),
        _ => bail!(
            "cannot tell the sequence and frame of a map (expected <sequence>/<frame>.npy with \
             UTF-8 names): {}",
            path.display()
        ),
    }
}

/// The downsampling factor recorded by `gt` for a map, if the map sits in a `gt` output.
fn recorded_downsample(map: &Path) -> Option<f64> {
    let root = map.parent()?.parent()?;
    let text = std::fs::read_to_string(root.join(GT_MARKER)).ok()?;
    let manifest: GtManifest = serde_json::from_str(&text).ok()?;
    Some(f64::from(manifest.downsample))
}

pub fn detect(args: &DetectArgs, ui: &Ui) -> Result<usize> {
    if let Some(k) = args.downsample
        && !(k.is_finite() && k > 0.0)
    {
        bail!("--downsample must be a positive number, not {k}");
    }
    let maps = collect_maps(&args.maps)?;
    // Name every output before writing any, so that two maps never write the same file.
    let mut targets: BTreeMap<(String, String), PathBuf> = BTreeMap::new();
    for map in &maps {
        let key = map_identity(map)?;
        if let Some(previous) = targets.insert(key.clone(), map.clone()) {
            bail!(
                "two maps are both sequence {} frame {}: {} and {}",
                key.0,
                key.1,
                previous.display(),
                map.display()
            );
        }
    }
    prepare_output_dir(&args.out, DETECT_MARKER, "detect")?;
    let bar = ui.progress(targets.len(), "detect");
    let counts: Vec<usize> = targets
        .par_iter()
        .progress_with(bar.clone())
        .map(|((sequence, frame), map_path)| -> Result<usize> {
            let map = crate::map_io::read_map(map_path)?;
            let downsample = args
                .downsample
                .or_else(|| recorded_downsample(map_path))
                .unwrap_or(2.0);
            let detections = crate::detection::extract_seps_full_res(map.view(), downsample)
                .with_context(|| format!("cannot extract SEPs from {}", map_path.display()))?;
            let predictions = Predictions {
                schema_version: SCHEMA_VERSION,
                sequence: sequence.clone(),
                frame: frame.clone(),
                downsample,
                source: Some(map_path.display().to_string()),
                seps: detections.iter().map(Detection::scored_sep).collect(),
                extra: Default::default(),
            };
            crate::predictions::write_predictions(&args.out, &predictions)?;
            Ok(predictions.seps.len())
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    crate::predictions::write_marker(
        &args.out,
        DETECT_MARKER,
        &serde_json::json!({ "kind": "stemmark-detect", "maps": counts.len() }),
    )?;
    finish_output_dir(&args.out, "detect")?;
    let total: usize = counts.iter().sum();
    ui.say(format!(
        "found {total} SEPs in {} maps; predictions in {}",
        counts.len(),
        args.out.display()
    ));
    Ok(total)
}

pub fn eval(args: &EvalArgs, ui: &Ui) -> Result<crate::report::Report> {
    let dataset = Dataset::open(&args.dataset)?;
    let gsd = dataset.meta.gsd_mm_per_px;
    let curve_thresholds = args
        .thresholds
        .clone()
        .unwrap_or_else(|| crate::evaluation::default_curve_thresholds(gsd));
    let table_threshold = args
        .table_threshold
        .unwrap_or_else(|| crate::evaluation::default_table_threshold(gsd));
    for distance in curve_thresholds.iter().chain([&table_threshold]) {
        distance
            .to_px(gsd)
            .with_context(|| format!("threshold {distance} for {}", args.dataset.display()))?;
    }
    let sequences = select_sequences(&dataset, &args.sequence)?;
    let (mut predictions, unknown) = crate::predictions::load_index(&dataset, &args.predictions)?;
    if unknown > 0 {
        tracing::warn!(
            "{unknown} predictions files name a sequence the dataset does not have; left out"
        );
    }
    let annotations = load_annotations(&dataset, &sequences, ui)?;

    let mut inputs: Vec<SequenceInput> = Vec::new();
    let mut skipped = 0usize;
    let mut unpredicted_sequences = 0usize;
    for seq in &sequences {
        let mut input = SequenceInput {
            id: seq.meta.id.clone(),
            ..SequenceInput::default()
        };
        for (_, i, ann) in annotations
            .iter()
            .filter(|(s, _, _)| std::ptr::eq(*s, *seq))
        {
            if !counts_as_annotated(ann.status, args.all_frames) {
                skipped += 1;
                continue;
            }
            let frame = &seq.frames[*i];
            // A frame without a predictions file was not predicted (a finished folder has a
            // file for every frame it predicted, empty or not): it is left out and counted, as
            // review mode leaves it out of its table.
            let Some(detections) = predictions
                .remove(&(seq.meta.id.clone(), frame.name.clone()))
                .map(|p| p.seps)
            else {
                input.not_predicted += 1;
                continue;
            };
            input.frame_names.push(frame.name.clone());
            input.frames.push(FrameInput {
                gt: ann.certain_seps(),
                uncertain: ann.uncertain_seps(),
                detections,
            });
        }
        if input.frames.is_empty() && input.not_predicted > 0 {
            unpredicted_sequences += 1;
            tracing::warn!(
                "sequence {}: none of its {} annotated frames has predictions in {}; left out",
                input.id,
                input.not_predicted,
                args.predictions.display()
            );
        }
        inputs.push(input);
    }
    let evaluated: usize = inputs.iter().map(|s| s.frames.len()).sum();
    let missing: usize = inputs.iter().map(|s| s.not_predicted).sum();
    if evaluated == 0 {
        if unpredicted_sequences > 0 {
            bail!(
                "no annotated frame of {} has predictions in {}",
                args.dataset.display(),
                args.predictions.display()
            );
        }
        bail!(
            "no frame of {} is done or reviewed and predicted; pass --all-frames to evaluate the others",
            args.dataset.display()
        );
    }
    if missing > 0 {
        tracing::warn!(
            "{missing} annotated frames have no predictions file in {}: left out",
            args.predictions.display()
        );
    }
    if !predictions.is_empty() {
        tracing::warn!(
            "{} predictions files match no evaluated frame; left out",
            predictions.len()
        );
    }
    if skipped > 0 {
        tracing::info!("skipped {skipped} frames not done (--all-frames includes them)");
    }
    let input = ReportInput {
        dataset_name: dataset.meta.name.clone(),
        gsd_mm_per_px: gsd,
        sequences: inputs,
        curve_thresholds,
        table_threshold,
        cut_off: args.cut_off,
    };
    let report = crate::report::build_report(&input).map_err(|e| match e {
        crate::report::ReportError::CutOff(_) => anyhow::anyhow!("--cut-off: {e}"),
        e => e.into(),
    })?;
    prepare_output_dir(&args.out, REPORT_MARKER, "eval")?;
    let written = crate::report::write_report(&report, &args.out)?;
    finish_output_dir(&args.out, "eval")?;
    ui.say(crate::report::summary_table(&report));
    ui.say(format!(
        "evaluated {evaluated} frames; wrote {}",
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(report)
}

pub fn demo(args: &DemoArgs, ui: &Ui) -> Result<()> {
    let dataset = args.out.join("dataset");
    if dataset.join("dataset.json").is_file() {
        ui.say(format!("using the demo dataset in {}", dataset.display()));
    } else {
        let synth_args = SynthArgs {
            out: dataset.clone(),
            seed: crate::synthetic::SynthConfig::default().seed,
            sequences: None,
            frames: args.frames,
            fields: Vec::new(),
            bit_depth: None,
            pose_errors: "independent".to_owned(),
        };
        synth(&synth_args, ui)?;
    }
    let problems = crate::dataset::validate_dataset(&dataset).problems;
    if let Some(first) = problems.first() {
        bail!(
            "the demo dataset has {} problem(s), the first: {first}",
            problems.len()
        );
    }
    ui.say(format!("validated {}: no problems", dataset.display()));
    let gt_dir = args.out.join("gt");
    gt(
        &GtArgs {
            dataset: dataset.clone(),
            sigma: None,
            downsample: None,
            sequence: Vec::new(),
            all_frames: false,
            preview: false,
            out: gt_dir.clone(),
        },
        ui,
    )?;
    let pred_dir = args.out.join("pred");
    detect(
        &DetectArgs {
            maps: vec![gt_dir],
            downsample: None,
            out: pred_dir.clone(),
        },
        ui,
    )?;
    eval(
        &EvalArgs {
            dataset,
            predictions: pred_dir,
            thresholds: None,
            table_threshold: None,
            sequence: Vec::new(),
            all_frames: false,
            cut_off: None,
            out: args.out.join("report"),
        },
        ui,
    )?;
    Ok(())
}
