//! Teaching the model this dataset from the workbench (DESIGN §6.1): Model → Train on this
//! dataset… (which sequences train and which validate, the steps with an estimate of the time,
//! the device and the start model), the training as a named job with its live loss and the
//! validation AP of each checkpoint, cancel and resume; when it ends the new model is the one in
//! use, it runs on the sequence on screen, and review mode compares it with the model before.
//! Model → Models of this dataset… lists `<dataset>/.stemmark/models/` and switches in one click.
//!
//! The training is [`crate::training::train`], what `stemmark train` runs, on a job thread: the
//! training package in its own Python process, this program validating each checkpoint. This
//! subsystem owns its state and its [`TrainAction`]s; its windows read the state, edit only
//! their own widgets and push actions.

mod next;
mod window;

pub use next::{MARKED, Suggestion};

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

pub(super) use window::{models_window, train_window};

use crate::network::{BUILTIN_ONNX, Network};
use crate::predictions::cache::{ModelKey, model_cache_dir};
use crate::training::{
    DatasetModel, Device, MODEL_FILE, ModelCard, Progress, StartModel, TrainError, TrainOptions,
    TrainOutcome, check_model_name, list_models, models_dir, next_model_name, unfinished_trainings,
};

use super::actions::{Action, JobKey};
use super::app::Workbench;
use super::jobs::JobProgress;
use super::messages::Level;
use super::predict::ModelSource;
use super::review::SourceChoice;

/// What a sequence does in a training.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Train,
    Validate,
    Unused,
}

/// The model a training starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StartChoice {
    /// The model in use (the built-in one until another is loaded): teach it more.
    InUse,
    Builtin,
    Scratch,
}

/// Steps a new training dialog proposes (`stemmark train`'s default).
pub const DEFAULT_STEPS: u32 = 300;

/// The widgets of the "Train on this dataset" window.
pub struct TrainDialog {
    pub open: bool,
    /// The dataset the roles belong to.
    root: Option<PathBuf>,
    /// Every sequence of the dataset, in order, with its role.
    pub roles: Vec<(String, Role)>,
    pub steps: u32,
    pub device: Device,
    pub start: StartChoice,
    /// The model's name: its folder in `<dataset>/.stemmark/models/`.
    pub name: String,
    /// The Python with the training package (empty: `STEMMARK_PYTHON`, else the default venv).
    pub python: String,
}

impl Default for TrainDialog {
    fn default() -> Self {
        Self {
            open: false,
            root: None,
            roles: Vec::new(),
            steps: DEFAULT_STEPS,
            device: Device::Cpu,
            start: StartChoice::InUse,
            name: String::new(),
            python: String::new(),
        }
    }
}

/// The model in use when a training started, so that the review can compare the new one with
/// it: its name and its folder in the prediction cache.
#[derive(Clone, Debug)]
struct Previous {
    origin: String,
    /// `None`: not loaded yet, i.e. the built-in model (its key is computed in the job).
    cache_key: Option<String>,
}

/// A training running in the job [`JobKey::Training`].
pub struct TrainRun {
    pub name: String,
    pub out: PathBuf,
    options: TrainOptions,
    progress: Arc<Mutex<Progress>>,
    previous: Previous,
}

impl TrainRun {
    /// Where the training is (phase, steps, losses, validations).
    pub fn progress(&self) -> Progress {
        self.progress.lock().map(|p| p.clone()).unwrap_or_default()
    }
}

/// What a training's job ended with: the outcome, and the previous model's prediction cache.
pub type TrainResult = Result<(Result<TrainOutcome, TrainError>, Option<PathBuf>), String>;

/// How long closing the window waits for a training to stop with its checkpoint.
pub(in crate::gui) const STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(15);

/// A finished training waiting for its model to load: then the model runs on the sequence on
/// screen and review mode compares it with the previous model.
struct AfterTraining {
    origin: String,
    previous: Option<(String, PathBuf)>,
}

/// What the training windows ask for.
#[must_use]
#[derive(Clone, Debug, PartialEq)]
pub enum TrainAction {
    Start,
    Cancel,
    /// Continue the training that stopped, with its options.
    Resume,
    /// Use a model of the dataset (its `model.onnx`).
    UseModel(PathBuf),
    UseBuiltin,
    /// Read the models folder again.
    Refresh,
}

/// The training subsystem's state.
#[derive(Default)]
pub struct TrainState {
    pub dialog: TrainDialog,
    /// "Models of this dataset" is shown.
    pub models_open: bool,
    /// The dataset's models, newest first, and its unfinished trainings, as last read.
    pub models: Vec<DatasetModel>,
    pub unfinished: Vec<String>,
    listed_for: Option<PathBuf>,
    /// The training running, if one is.
    pub running: Option<TrainRun>,
    /// The options of a training that stopped before its end: Resume runs them again.
    pub resumable: Option<TrainOptions>,
    pub outcome: Option<(Level, String)>,
    /// The card of the last training that finished in this session.
    pub last_card: Option<ModelCard>,
    after: Option<AfterTraining>,
    /// The stemmark program the training validates with (`None`: this program). The tests set
    /// it: their process is not stemmark.
    pub program: Option<PathBuf>,
}

impl TrainState {
    /// Forgets what belongs to the dataset that was open; a training running for it goes on
    /// (it writes into that dataset's models folder).
    pub fn forget_dataset(&mut self) {
        self.dialog.root = None;
        self.models.clear();
        self.unfinished.clear();
        self.listed_for = None;
        self.after = None;
    }
}

impl Workbench {
    // ---- Queries (also used by the tests) ----

    /// The training subsystem's state.
    pub fn training(&self) -> &TrainState {
        &self.train
    }

    /// Sets the program the training validates with (`stemmark`); tests name the real binary.
    pub fn set_training_program(&mut self, program: PathBuf) {
        self.train.program = Some(program);
    }

    /// The dialog's widgets, as a user sets them (tests).
    pub fn train_dialog_mut(&mut self) -> &mut TrainDialog {
        &mut self.train.dialog
    }

    // ---- Commands and actions ----

    pub(in crate::gui) fn open_train_dialog(&mut self) {
        if self.doc.is_none() {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        }
        self.train.dialog.open = true;
        self.prepare_train_dialog();
    }

    pub(in crate::gui) fn open_models_window(&mut self) {
        if self.doc.is_none() {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        }
        self.train.models_open = true;
        self.list_dataset_models(true);
    }

    /// Fills the dialog for the open dataset: sequences with finished frames train, except the
    /// last of several, which validates; a fresh model name.
    fn prepare_train_dialog(&mut self) {
        let Some(doc) = &self.doc else { return };
        let root = doc.dataset.root.clone();
        if self.train.dialog.root.as_ref() != Some(&root) {
            let finished: Vec<(String, bool)> = (0..doc.dataset.sequences.len())
                .filter_map(|s| {
                    let seq = doc.dataset.sequences.get(s)?;
                    Some((seq.id().to_owned(), doc.progress(s).0 > 0))
                })
                .collect();
            let with_frames = finished.iter().filter(|(_, f)| *f).count();
            let last = finished.iter().rposition(|(_, f)| *f);
            self.train.dialog.roles = finished
                .iter()
                .enumerate()
                .map(|(i, (id, f))| {
                    let role = match (f, Some(i) == last && with_frames > 1) {
                        (false, _) => Role::Unused,
                        (true, true) => Role::Validate,
                        (true, false) => Role::Train,
                    };
                    (id.clone(), role)
                })
                .collect();
            self.train.dialog.name = next_model_name(&root);
            self.train.dialog.root = Some(root);
        }
        self.list_dataset_models(false);
    }

    /// Reads the dataset's models folder (when `force`, or when it was read for another one).
    fn list_dataset_models(&mut self, force: bool) {
        let Some(doc) = &self.doc else { return };
        let root = doc.dataset.root.clone();
        if force || self.train.listed_for.as_ref() != Some(&root) {
            self.train.models = list_models(&root);
            self.train.unfinished = unfinished_trainings(&root);
            self.train.listed_for = Some(root);
        }
    }

    pub(in crate::gui) fn apply_train_action(&mut self, action: TrainAction) {
        match action {
            TrainAction::Start => self.start_training(false),
            TrainAction::Resume => self.start_training(true),
            TrainAction::Cancel => self.jobs.cancel(JobKey::Training),
            TrainAction::UseModel(path) => self.use_model(ModelSource::File(path)),
            TrainAction::UseBuiltin => self.use_builtin_model(),
            TrainAction::Refresh => self.list_dataset_models(true),
        }
    }

    /// The options the dialog stands for, or why it cannot train.
    fn training_options(&self) -> Result<TrainOptions, String> {
        let doc = self.doc.as_ref().ok_or("Open a dataset first")?;
        if doc.dataset.is_read_only() {
            return Err(format!(
                "{} is read-only here: save it in stemmark's format (Save as… in the File menu) \
                 to train on it",
                doc.name()
            ));
        }
        let d = &self.train.dialog;
        let name = d.name.trim();
        check_model_name(name).map_err(|e| format!("Model name {e}"))?;
        let of = |role: Role| -> Vec<String> {
            d.roles
                .iter()
                .filter(|(_, r)| *r == role)
                .map(|(n, _)| n.clone())
                .collect()
        };
        let train = of(Role::Train);
        if train.is_empty() {
            return Err("Choose at least one sequence to train on".into());
        }
        let start = match d.start {
            StartChoice::Scratch => StartModel::Scratch,
            StartChoice::Builtin => StartModel::Builtin,
            StartChoice::InUse => match self.model.loaded.as_ref() {
                Some(m) if !m.builtin => StartModel::File(PathBuf::from(&m.origin)),
                _ => StartModel::Builtin,
            },
        };
        let python = d.python.trim();
        Ok(TrainOptions {
            dataset: doc.dataset.root.clone(),
            train,
            val: of(Role::Validate),
            start,
            steps: d.steps.max(1),
            device: d.device,
            python: (!python.is_empty()).then(|| PathBuf::from(python)),
            out: models_dir(&doc.dataset.root).join(name),
            resume: false,
            seed: 0,
            sigma_px: None,
            batch: 8,
            crop: None,
            lr: None,
            val_every: None,
            threads: None,
            program: self.train.program.clone(),
        })
    }

    fn start_training(&mut self, resume: bool) {
        if self.train.running.is_some() {
            self.message(Level::Info, "A training is running already".into());
            return;
        }
        if !self.all_saved() {
            self.train.outcome = Some((
                Level::Warning,
                "Edits are still being saved: start again in a moment (training reads the \
                 frames from disk)"
                    .into(),
            ));
            return;
        }
        let options = if resume {
            match self.train.resumable.clone() {
                Some(mut o) => {
                    o.resume = true;
                    o
                }
                None => return,
            }
        } else {
            match self.training_options() {
                Ok(o) => o,
                Err(e) => {
                    self.train.outcome = Some((Level::Error, e));
                    return;
                }
            }
        };
        let name = options
            .out
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let previous = Previous {
            origin: self.model.loaded.as_ref().map_or_else(
                || crate::network::BUILTIN_ORIGIN.to_owned(),
                |m| m.origin.clone(),
            ),
            cache_key: self.model.loaded.as_ref().map(|m| m.cache_key.clone()),
        };
        let progress = Arc::new(Mutex::new(Progress::default()));
        let shared = Arc::clone(&progress);
        let thread_options = options.clone();
        let repaint = self.repaint.clone();
        let key = previous.cache_key.clone();
        let work = move |job: &JobProgress| {
            let mut on_progress = |p: &Progress| {
                if p.phase == "training" {
                    job.set(p.done as usize, p.total as usize);
                }
                if let Ok(mut shared) = shared.lock() {
                    *shared = p.clone();
                }
                repaint.request();
            };
            let outcome =
                crate::training::train(&thread_options, &mut on_progress, job.cancel_flag());
            // The previous model's cache folder, where its predictions of this dataset are.
            let key = key.or_else(|| {
                let network = Network::builtin().ok()?;
                Some(
                    ModelKey::of(BUILTIN_ONNX, network.info().downsample)
                        .as_str()
                        .to_owned(),
                )
            });
            let dir = key.map(|k| model_cache_dir(&thread_options.dataset, &k));
            (outcome, dir)
        };
        let job = self.jobs.spawn(
            JobKey::Training,
            &format!("Training {name}"),
            work,
            |result| Action::TrainDone(Box::new(result)),
        );
        match job {
            Ok(()) => {
                self.train.outcome = None;
                self.train.resumable = None;
                self.train.running = Some(TrainRun {
                    name,
                    out: options.out.clone(),
                    options,
                    progress,
                    previous,
                });
            }
            Err(e) => self.train.outcome = Some((Level::Error, e)),
        }
    }

    /// The training's job ended.
    pub(in crate::gui) fn training_ended(&mut self, result: TrainResult) {
        let Some(job) = self.train.running.take() else {
            return;
        };
        self.list_dataset_models(true);
        match result {
            Ok((Ok(outcome), previous_dir)) => {
                let card = &outcome.card;
                let scored = card.validation_ap.map_or_else(
                    || "no validation score".to_owned(),
                    |ap| format!("validation AP {ap:.3}"),
                );
                let text = format!(
                    "Trained {}: {} steps on {} frames in {:.1} min, {scored} (step {}); now in use",
                    job.name,
                    card.steps,
                    card.train.frames,
                    card.seconds / 60.0,
                    card.chosen_step
                        .map_or_else(|| "–".to_owned(), |s| s.to_string()),
                );
                self.message(Level::Info, text.clone());
                self.train.outcome = Some((Level::Info, text));
                self.train.last_card = Some(card.clone());
                let model = outcome.dir.join(MODEL_FILE);
                self.train.after = Some(AfterTraining {
                    origin: model.display().to_string(),
                    previous: previous_dir.map(|d| (job.previous.origin.clone(), d)),
                });
                self.use_model(ModelSource::File(model));
                if let Some(root) = self.doc.as_ref().map(|d| d.dataset.root.clone()) {
                    self.train.dialog.name = next_model_name(&root);
                }
            }
            Ok((Err(e), _)) => {
                let resumable = crate::training::work_dir(&job.out)
                    .join("checkpoints")
                    .join("last.pt")
                    .is_file();
                let text = if resumable {
                    format!("{}: {e} (Resume goes on from its checkpoint)", job.name)
                } else {
                    format!("{}: {e}", job.name)
                };
                let level = if matches!(e, TrainError::Cancelled { .. }) {
                    Level::Warning
                } else {
                    Level::Error
                };
                self.message(level, text.clone());
                self.train.outcome = Some((level, text));
                if resumable {
                    self.train.resumable = Some(job.options.clone());
                }
                // Its work folder (with the log the message names) keeps the name taken.
                if let Some(root) = self.doc.as_ref().map(|d| d.dataset.root.clone()) {
                    self.train.dialog.name = next_model_name(&root);
                }
            }
            Err(died) => {
                self.message(Level::Error, died.clone());
                self.train.outcome = Some((Level::Error, died));
            }
        }
    }

    /// Once the trained model is the one in use: review mode on, the model run on the sequence
    /// on screen, and the previous model's predictions of the dataset (when it made any)
    /// opened as Compare with.
    pub(in crate::gui) fn compare_after_training(&mut self) {
        let ready = self.train.after.as_ref().is_some_and(|a| {
            !self.model.is_loading()
                && self
                    .model
                    .loaded
                    .as_ref()
                    .is_some_and(|m| m.origin == a.origin)
        });
        if !ready {
            return;
        }
        let Some(after) = self.train.after.take() else {
            return;
        };
        self.review.open = true;
        self.review.source = SourceChoice::Model;
        match after.previous {
            Some((origin, dir)) if dir.join(crate::predictions::PREDICT_MARKER).is_file() => {
                self.open_predictions_to_compare(dir, format!("{origin} (before training)"));
            }
            Some((origin, _)) => self.message(
                Level::Info,
                format!(
                    "{origin}, the model before, has no predictions of this dataset to compare \
                     with: use it, run it on the sequence (Shift+R), then pick it in Compare with"
                ),
            ),
            None => {}
        }
        self.run_model_on_sequence();
    }
}
