//! `stemmark export`: sequence-disjoint splits with the paper's augmentation, as `.npy` or plantcentroids.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

use super::Ui;
use crate::dataset::Dataset;
use crate::export::space::{available_bytes, bytes_under};
use crate::export::{
    AugmentParams, ExportOptions, Format, InputDtype, Split, SplitSpec, plan, read_splits_file,
    run_export,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DtypeArg {
    Uint8,
    Float32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    Npy,
    Plantcentroids,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The dataset folder
    pub dataset: PathBuf,
    /// Sequences of the training split, e.g. A-W4,G-W5
    #[arg(long, value_delimiter = ',')]
    pub train: Option<Vec<String>>,
    /// Sequences of the validation split
    #[arg(long, value_delimiter = ',')]
    pub val: Option<Vec<String>>,
    /// Sequences of the test split
    #[arg(long, value_delimiter = ',')]
    pub test: Option<Vec<String>>,
    /// Read the splits from <dataset>/splits.json instead
    #[arg(long, conflicts_with_all = ["train", "val", "test"])]
    pub from_splits: bool,
    /// Output folder (new, empty, or an interrupted export of the same parameters to resume)
    #[arg(long)]
    pub out: PathBuf,
    /// Rotations by k·360°/n
    #[arg(long, default_value_t = 8)]
    pub rotations: u32,
    /// 1 (none) or 2 (none and left-right)
    #[arg(long, default_value_t = 2)]
    pub mirrors: u32,
    /// Random crops per rotation and mirror
    #[arg(long, default_value_t = 4)]
    pub crops: u32,
    /// Side of a sample in pixels of the downsampled frame
    #[arg(long, default_value_t = 512)]
    pub crop_size: u32,
    /// Area-average downsampling factor
    #[arg(long, default_value_t = 2)]
    pub downsample: u32,
    /// Sigma of the ground truth in sample pixels (default: the dataset's)
    #[arg(long)]
    pub sigma: Option<f64>,
    /// Random seed: the same seed gives the same bytes
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Input array type
    #[arg(long, value_enum, default_value_t = DtypeArg::Uint8)]
    pub dtype: DtypeArg,
    /// npy: augmented samples; plantcentroids: whole frames in the public layout (SEPs quantised
    /// to pixels)
    #[arg(long, value_enum, default_value_t = FormatArg::Npy)]
    pub format: FormatArg,
    /// Also export frames whose status is not done or reviewed
    #[arg(long)]
    pub include_unfinished: bool,
    /// Start even when the estimate is above the free space on the output's disk
    #[arg(long)]
    pub force: bool,
}

/// Plans, prints the plan, and runs the export with a progress bar.
pub fn run(args: &ExportArgs, ui: &Ui) -> Result<()> {
    let dataset = Dataset::open(&args.dataset)?;
    let spec = if args.from_splits {
        read_splits_file(&dataset.root)?
    } else {
        SplitSpec::new(args.train.clone(), args.val.clone(), args.test.clone())
    };
    let options = ExportOptions {
        augment: AugmentParams {
            rotations: args.rotations,
            mirrors: args.mirrors,
            crops: args.crops,
            crop_size: args.crop_size,
            downsample: args.downsample,
            sigma_px: args.sigma.unwrap_or(dataset.meta.default_sigma_px),
            seed: args.seed,
        },
        dtype: match args.dtype {
            DtypeArg::Uint8 => InputDtype::Uint8,
            DtypeArg::Float32 => InputDtype::Float32,
        },
        format: match args.format {
            FormatArg::Npy => Format::Npy,
            FormatArg::Plantcentroids => Format::Plantcentroids,
        },
        include_unfinished: args.include_unfinished,
    };
    let plan = plan(&dataset, &spec, &options)
        .with_context(|| format!("cannot plan the export of {}", args.dataset.display()))?;
    for split in Split::ALL {
        if let Some(s) = plan.split(split) {
            ui.say(format!(
                "{split:>5}: {} ({} frames, {} samples, {:.1} MB)",
                s.sequences.join(", "),
                s.frames.len(),
                plan.sample_count(split),
                plan.estimated_bytes(split) as f64 / 1e6
            ));
        }
    }
    if !plan.left_out.is_empty() {
        ui.say(format!(
            "left out {} frame(s) not done or reviewed (--include-unfinished exports them), e.g. {} {}",
            plan.left_out.len(),
            plan.left_out[0].sequence,
            plan.left_out[0].frame
        ));
    }
    check_free_space(&plan, args)?;
    let bar = ui.progress(plan.total_samples(), "exporting");
    let progress = |done: usize, _total: usize| bar.set_position(done as u64);
    let cancel = AtomicBool::new(false);
    let summary = run_export(&plan, &args.out, &progress, &cancel)
        .with_context(|| format!("export into {} failed", args.out.display()))?;
    bar.finish_and_clear();
    ui.say(format!(
        "wrote {} samples ({} already there) into {}",
        summary.written,
        summary.skipped,
        args.out.display()
    ));
    Ok(())
}

/// Refuses an export whose estimate (less what an interrupted run already wrote there) is above
/// the free space on the output's disk, with the figures; `--force` goes on regardless.
fn check_free_space(plan: &crate::export::ExportPlan, args: &ExportArgs) -> Result<()> {
    if args.force {
        return Ok(());
    }
    let needed = plan
        .total_estimated_bytes()
        .saturating_sub(bytes_under(&args.out));
    let free = match available_bytes(&args.out) {
        Ok(free) => free,
        Err(e) => {
            tracing::warn!("cannot tell the free space for {}: {e}", args.out.display());
            return Ok(());
        }
    };
    if needed > free {
        anyhow::bail!(
            "the export needs about {:.1} MB ({} samples) but only {:.1} MB are free on the disk \
             of the output folder; free some space, choose fewer samples or another disk, or pass \
             --force to start anyway: {}",
            needed as f64 / 1e6,
            plan.total_samples(),
            free as f64 / 1e6,
            args.out.display()
        );
    }
    Ok(())
}
