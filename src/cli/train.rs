//! `stemmark train`: fine-tunes the model on a dataset's finished frames (DESIGN §6.1).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Result;
use clap::{Args, ValueEnum};

use super::Ui;
use crate::training::{Device, StartModel, TrainOptions, train};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DeviceArg {
    Cpu,
    Cuda,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The dataset folder
    pub dataset: PathBuf,
    /// Sequences whose done and reviewed frames train the model, e.g. A-W4,C-W6
    #[arg(long, value_delimiter = ',', required = true)]
    pub train: Vec<String>,
    /// Validation sequences (default: a seeded fifth of the training frames, held out whole)
    #[arg(long, value_delimiter = ',')]
    pub val: Vec<String>,
    /// The model to start from: builtin, scratch, or an ONNX file (or a training checkpoint .pt)
    #[arg(
        long = "from",
        default_value = "builtin",
        value_name = "builtin|MODEL.onnx|scratch"
    )]
    pub start: String,
    /// Optimiser steps (batches of --batch crops)
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Where to train
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    pub device: DeviceArg,
    /// The Python with the training package (default: $STEMMARK_PYTHON, else
    /// ~/.venvs/stemmark-train/bin/python)
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// The model's folder (model.onnx, card.json, log.jsonl); must not exist
    #[arg(long)]
    pub out: PathBuf,
    /// Continue an interrupted training of the same --out
    #[arg(long)]
    pub resume: bool,
    /// Seeds the held-out frames and the training
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sigma of the ground truth in px of the network's input (default: the start model's)
    #[arg(long)]
    pub sigma: Option<f64>,
    /// Crops per step
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..))]
    pub batch: u32,
    /// Side of the training crops (default 256, less on small frames)
    #[arg(long)]
    pub crop: Option<u32>,
    /// Peak learning rate (default 1e-3 fine-tuning, 2e-3 from scratch)
    #[arg(long)]
    pub lr: Option<f64>,
    /// Steps between validations (default: a third of the steps)
    #[arg(long)]
    pub val_every: Option<u32>,
    /// CPU threads of the model (default 1: on 2 cores the data loader takes the other)
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: &TrainArgs, ui: &Ui) -> Result<()> {
    let options = TrainOptions {
        dataset: args.dataset.clone(),
        train: args.train.clone(),
        val: args.val.clone(),
        start: StartModel::parse(&args.start),
        steps: args.steps,
        device: match args.device {
            DeviceArg::Cpu => Device::Cpu,
            DeviceArg::Cuda => Device::Cuda,
        },
        python: args.python.clone(),
        out: args.out.clone(),
        resume: args.resume,
        seed: args.seed,
        sigma_px: args.sigma,
        batch: args.batch,
        crop: args.crop,
        lr: args.lr,
        val_every: args.val_every,
        threads: args.threads,
        program: None,
    };
    // Ctrl-C and SIGTERM stop the training at its next step with a checkpoint.
    let cancel = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register(signal, Arc::clone(&cancel));
    }
    let bar = ui.progress(args.steps as usize, "training");
    let mut phase = String::new();
    let mut on_progress = |p: &crate::training::Progress| {
        if p.phase != phase {
            phase.clone_from(&p.phase);
            bar.set_message(p.phase.clone());
        }
        if p.phase == "training" {
            bar.set_length(p.total.max(1));
            bar.set_position(p.done);
            let mut msg = match p.loss {
                Some(loss) => format!("loss {loss:.5}"),
                None => "training".to_owned(),
            };
            if let Some(last) = p.checkpoints.last() {
                msg.push_str(&format!(" · val AP {:.3}", last.mean_ap));
            }
            bar.set_message(msg);
        }
    };
    let outcome = train(&options, &mut on_progress, &cancel);
    bar.finish_and_clear();
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            if cancel.load(Ordering::Relaxed) {
                anyhow::bail!("{e}");
            }
            return Err(e.into());
        }
    };
    let card = &outcome.card;
    let names = |c: &crate::training::FrameCounts| {
        c.sequences.keys().cloned().collect::<Vec<_>>().join(", ")
    };
    ui.say(format!(
        "trained on {} frames of {}, validated on {} frames of {} ({}), {} steps from {} in {:.1} min",
        card.train.frames,
        names(&card.train),
        card.validation.frames,
        names(&card.validation),
        card.validation_kind,
        card.steps,
        card.start,
        card.seconds / 60.0
    ));
    for c in &card.checkpoints {
        let mad = c
            .mean_mad_mm()
            .map_or(String::new(), |m| format!(", MAD {m:.2} mm"));
        let kept = if Some(c.step) == card.chosen_step {
            "  (kept)"
        } else {
            ""
        };
        ui.say(format!(
            "  step {:>5}: validation AP {:.3} at {}{mad}{kept}",
            c.step, c.mean_ap, c.threshold
        ));
    }
    ui.say(format!("wrote {}", outcome.dir.display()));
    Ok(())
}
