//! Teaching the model a field (DESIGN §6.1): what `stemmark train` does.
//!
//! The chosen sequences' done and reviewed frames are exported whole (one downsampled frame per
//! sample, as the built-in recipe does; the training package augments on the fly), the training
//! package runs in its own Python as a child process, validating with `stemmark predict` and
//! `stemmark eval` (this very binary) at each checkpoint and keeping the best, and the model is
//! written into its folder whole, then renamed into place: `model.onnx`, `card.json`,
//! `log.jsonl`. The app never imports Python; it reads the child's JSON-lines log for progress.
//!
//! Training and validation are whole frames of different sequences (`--val`), or, without it, a
//! seeded fifth of the training frames held out whole: never crops of one frame on both sides.

mod card;
mod models;
mod python;
mod run;
pub mod suggest;

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::dataset::{Dataset, FrameStatus};

pub use card::{CARD_FILE, CARD_KIND, CheckpointScore, FrameCounts, ModelCard, SequenceScore};
pub use models::{
    DEFAULT_CPU_SECONDS_PER_STEP, DatasetModel, MODELS_DIR, check_model_name, estimate_seconds,
    list_models, models_dir, next_model_name, unfinished_trainings,
};
pub use python::{PythonCheck, find_python};
pub use run::{MODEL_FILE, Progress, TrainOutcome, train};

/// Where the training package is installed by default (training/README.md's command), used
/// when neither `--python` nor `STEMMARK_PYTHON` names an interpreter: `~/.venvs/stemmark-train`.
pub const DEFAULT_VENV: &str = ".venvs/stemmark-train";
/// The environment variable naming the Python that has the training package.
pub const PYTHON_ENV: &str = "STEMMARK_PYTHON";
/// Share of the training frames held out for validation when no validation sequence is given.
pub const HELD_OUT_SHARE: f64 = 0.2;

/// The model training starts from.
#[derive(Clone, Debug, PartialEq)]
pub enum StartModel {
    /// The built-in network (fine-tuning; the default).
    Builtin,
    /// A contract ONNX file of a known preset, or a training checkpoint (`.pt`).
    File(PathBuf),
    /// Fresh weights.
    Scratch,
}

impl StartModel {
    /// `builtin`, `scratch`, or a path.
    pub fn parse(text: &str) -> Self {
        match text {
            "builtin" | "built-in" => Self::Builtin,
            "scratch" => Self::Scratch,
            path => Self::File(PathBuf::from(path)),
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Self::Builtin => "the built-in model".to_owned(),
            Self::File(p) => p.display().to_string(),
            Self::Scratch => "fresh weights (from scratch)".to_owned(),
        }
    }
}

/// Where the training runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    Cpu,
    Cuda,
}

impl Device {
    pub fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Cuda => "cuda",
        }
    }
}

/// What to train.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    pub dataset: PathBuf,
    pub train: Vec<String>,
    /// Validation sequences; empty: hold out [`HELD_OUT_SHARE`] of the training frames.
    pub val: Vec<String>,
    pub start: StartModel,
    pub steps: u32,
    pub device: Device,
    /// The Python with the training package; `None`: `STEMMARK_PYTHON`, else the default venv.
    pub python: Option<PathBuf>,
    /// The model's folder; must not exist yet.
    pub out: PathBuf,
    /// Continue an interrupted run of the same options.
    pub resume: bool,
    /// Seeds the held-out frames and the training.
    pub seed: u64,
    /// σ of the ground truth in px of the network's input; `None`: the start model's, else the
    /// dataset's default.
    pub sigma_px: Option<f64>,
    pub batch: u32,
    /// Side of the training crops; `None`: 256, or less on small frames.
    pub crop: Option<u32>,
    /// Peak learning rate; `None`: 1e-3 fine-tuning, 2e-3 from scratch.
    pub lr: Option<f64>,
    /// Steps between validations (checkpoints); `None`: a third of the steps.
    pub val_every: Option<u32>,
    /// CPU threads of the model in the child (`None`: 1, which is fastest on 2 cores).
    pub threads: Option<usize>,
    /// The stemmark program the training package validates with (`predict` and `eval`);
    /// `None`: this very program.
    pub program: Option<PathBuf>,
}

/// One frame of the plan.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlannedFrame {
    pub sequence: String,
    pub frame: String,
}

/// Which frames train and which validate, known before anything is written.
#[derive(Clone, Debug)]
pub struct TrainPlan {
    pub train: Vec<PlannedFrame>,
    pub val: Vec<PlannedFrame>,
    /// True when `val` was held out of the training sequences (no `--val`).
    pub held_out: bool,
    /// Largest frame side, full resolution: sets the export's sample size.
    pub max_side: u32,
}

/// Why training cannot start or did not finish, in words for the user.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{0}")]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error("{0}")]
    Export(#[from] crate::export::ExportError),
    #[error("--steps must be 1 or more")]
    NoSteps,
    #[error("no training sequence given (--train A-W4,B-W5)")]
    NoTrainSequences,
    #[error("{name} is not a sequence of {root} (it has {known})")]
    UnknownSequence {
        name: String,
        root: PathBuf,
        known: String,
    },
    #[error(
        "{sequence} has no frame marked done or reviewed ({frames} frames); only finished frames \
         teach the model: mark some done in the workbench (or with their annotation status)"
    )]
    NoFinishedFrames { sequence: String, frames: usize },
    #[error(
        "--val {0} is a training sequence too; validation must be other sequences (or leave --val \
         out to hold out a fifth of the training frames)"
    )]
    ValidationLeak(String),
    #[error(
        "only {0} finished training frame: too few to hold out validation frames; pass --val with \
         another sequence"
    )]
    TooFewToHoldOut(usize),
    #[error("{0}")]
    Python(String),
    #[error("{path}: {what}")]
    Output { path: PathBuf, what: String },
    #[error("{what}: {source} ({path})")]
    Io {
        what: String,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Training(String),
    #[error(
        "cancelled at step {step}; the checkpoint is kept: run it again with --resume to go on"
    )]
    Cancelled { step: u32 },
}

impl TrainError {
    pub(crate) fn io(what: impl Into<String>, path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            what: what.into(),
            path: path.to_owned(),
            source,
        }
    }
}

/// Plans which frames train and validate: every training and validation sequence must exist and
/// have finished frames; a validation sequence may not also train; without validation sequences
/// a seeded share of the training frames is held out whole.
pub fn plan(dataset: &Dataset, options: &TrainOptions) -> Result<TrainPlan, TrainError> {
    if options.steps == 0 {
        return Err(TrainError::NoSteps);
    }
    if options.train.is_empty() {
        return Err(TrainError::NoTrainSequences);
    }
    let canonical = |name: &str| -> Result<String, TrainError> {
        dataset
            .sequence(name)
            .map(|s| s.id().to_owned())
            .ok_or_else(|| TrainError::UnknownSequence {
                name: name.to_owned(),
                root: dataset.root.clone(),
                known: match dataset.sequence_ids() {
                    k if k.is_empty() => "no sequences".to_owned(),
                    k => format!("sequences {k}"),
                },
            })
    };
    let train_ids = options
        .train
        .iter()
        .map(|n| canonical(n))
        .collect::<Result<Vec<_>, _>>()?;
    let val_ids = options
        .val
        .iter()
        .map(|n| canonical(n))
        .collect::<Result<Vec<_>, _>>()?;
    let leaked: Vec<&str> = val_ids
        .iter()
        .filter(|v| train_ids.contains(v))
        .map(String::as_str)
        .collect();
    if !leaked.is_empty() {
        return Err(TrainError::ValidationLeak(leaked.join(", ")));
    }
    let mut max_side = 0;
    let mut finished = |ids: &[String]| -> Result<Vec<PlannedFrame>, TrainError> {
        let mut out = Vec::new();
        for id in ids {
            let Some(seq) = dataset.sequence(id) else {
                continue;
            };
            let before = out.len();
            for frame in &seq.frames {
                let annotation = dataset.load_annotation(seq, frame)?;
                if matches!(annotation.status, FrameStatus::Done | FrameStatus::Reviewed) {
                    max_side = max_side
                        .max(annotation.image.width)
                        .max(annotation.image.height);
                    out.push(PlannedFrame {
                        sequence: id.clone(),
                        frame: frame.name.clone(),
                    });
                }
            }
            if out.len() == before {
                return Err(TrainError::NoFinishedFrames {
                    sequence: id.clone(),
                    frames: seq.frames.len(),
                });
            }
        }
        Ok(out)
    };
    let mut train = finished(&train_ids)?;
    let mut val = finished(&val_ids)?;
    let held_out = val_ids.is_empty();
    if held_out {
        if train.len() < 2 {
            return Err(TrainError::TooFewToHoldOut(train.len()));
        }
        let n_val =
            ((train.len() as f64 * HELD_OUT_SHARE).round() as usize).clamp(1, train.len() - 1);
        let mut order: Vec<usize> = (0..train.len()).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(options.seed));
        let mut chosen: Vec<usize> = order[..n_val].to_vec();
        chosen.sort_unstable();
        for &i in chosen.iter().rev() {
            val.push(train.remove(i));
        }
        val.reverse();
    }
    Ok(TrainPlan {
        train,
        val,
        held_out,
        max_side,
    })
}

/// The folder where an unfinished training of `out` keeps its export, checkpoints and log:
/// `.<name>.training` beside it (so the models folder never holds a half-written model).
pub fn work_dir(out: &Path) -> PathBuf {
    beside(out, "training")
}

/// `.<name>.<what>` beside `out`.
fn beside(out: &Path, what: &str) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".to_owned());
    out.with_file_name(format!(".{name}.{what}"))
}

/// The export's sample side for frames whose larger side is `max_side` at full resolution: the
/// downsampled side rounded up to the network's stride, so a whole frame fits one sample.
pub fn sample_side(max_side: u32, downsample: u32) -> u32 {
    let side = max_side.div_ceil(downsample.max(1)).max(16);
    side.div_ceil(16) * 16
}

/// Training crops: 256 px, or the sample side on frames smaller than that.
pub fn crop_side(sample: u32) -> u32 {
    sample.min(256)
}
