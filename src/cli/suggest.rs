//! `stemmark suggest`: which unfinished frames of a sequence to annotate next, the ones the model
//! is least sure of first (DESIGN §6.1).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::Ui;
use super::commands::select_sequences;
use crate::dataset::{Dataset, FrameStatus, load_frame_image};
use crate::network::Network;
use crate::training::suggest::{DEFAULT_BAND, DEFAULT_CUT_OFF, rank};

#[derive(Debug, Args)]
pub struct SuggestArgs {
    /// The dataset folder
    pub dataset: PathBuf,
    /// The model (default: the built-in one), e.g. a `stemmark train` folder's model.onnx
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The sequence whose unfinished frames are ranked
    #[arg(long)]
    pub sequence: String,
    /// How many frames to list
    #[arg(long, default_value_t = 10)]
    pub n: usize,
    /// The score cut-off review mode uses: detections scored within --band of it are unsure
    #[arg(long, default_value_t = DEFAULT_CUT_OFF)]
    pub cut_off: f64,
    /// Half width of the unsure band around the cut-off
    #[arg(long, default_value_t = DEFAULT_BAND)]
    pub band: f64,
}

/// A frame's unsureness: detections near the cut-off, and how near.
#[derive(Clone, Debug, PartialEq)]
pub struct Unsure {
    pub frame: String,
    pub status: FrameStatus,
    /// Detections scored within the band around the cut-off.
    pub unsure: usize,
    /// Sum over those of 1 − |score − cut-off| / band: 1 for a detection at the cut-off.
    pub closeness: f64,
    pub detections: usize,
}

pub fn run(args: &SuggestArgs, ui: &Ui) -> Result<Vec<Unsure>> {
    if !(args.cut_off.is_finite() && args.band.is_finite() && args.band > 0.0) {
        anyhow::bail!("--cut-off must be a number and --band a number above 0");
    }
    let network = match &args.model {
        Some(path) => Network::load(path)?,
        None => Network::builtin()?,
    };
    let dataset = Dataset::open(&args.dataset)?;
    let sequences = select_sequences(&dataset, std::slice::from_ref(&args.sequence))?;
    let Some(seq) = sequences.first() else {
        anyhow::bail!(
            "{} is not a sequence of {}",
            args.sequence,
            dataset.root.display()
        );
    };
    let mut frames = Vec::new();
    for frame in &seq.frames {
        let annotation = dataset.load_annotation(seq, frame)?;
        if !matches!(annotation.status, FrameStatus::Done | FrameStatus::Reviewed) {
            frames.push((frame, annotation.status));
        }
    }
    if frames.is_empty() {
        ui.say(format!("{}: every frame is done or reviewed", seq.id()));
        return Ok(Vec::new());
    }
    let bar = ui.progress(frames.len(), "predicting");
    let mut scores = Vec::with_capacity(frames.len());
    for (frame, _) in &frames {
        let image = load_frame_image(frame)
            .with_context(|| format!("cannot read frame {} of {}", frame.name, seq.id()))?;
        let prediction = network
            .predict_frame(&image)
            .with_context(|| format!("frame {} of {}", frame.name, seq.id()))?;
        scores.push(
            prediction
                .seps
                .iter()
                .map(|d| d.score)
                .collect::<Vec<f64>>(),
        );
        bar.inc(1);
    }
    bar.finish_and_clear();
    let ranked = rank(&scores, args.cut_off, args.band);
    let out: Vec<Unsure> = ranked
        .iter()
        .take(args.n)
        .filter_map(|u| {
            let (frame, status) = frames.get(u.index)?;
            Some(Unsure {
                frame: frame.name.clone(),
                status: *status,
                unsure: u.unsure,
                closeness: u.closeness,
                detections: scores.get(u.index).map_or(0, Vec::len),
            })
        })
        .collect();
    ui.say(format!(
        "{} of {} unfinished frames of {}, the model least sure first (detections scored {:.2}-{:.2}):",
        out.len(),
        frames.len(),
        seq.id(),
        args.cut_off - args.band,
        args.cut_off + args.band
    ));
    for u in &out {
        super::print_line(format!(
            "{}\t{} unsure of {} detections\t{:?}",
            u.frame, u.unsure, u.detections, u.status
        ));
    }
    Ok(out)
}
