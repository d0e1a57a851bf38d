//! The model in the workbench (DESIGN §6): "Run model" on the frame on screen and on its
//! sequence, on the model thread ([`worker`]), which loads the model once (lazily: the built-in
//! one, unless another was loaded) and keeps it. Predictions are held in memory per (model,
//! sequence, frame), shown over the frame as a likelihood overlay with the predicted SEPs, and
//! forgotten when the model or the dataset changes.

mod worker;

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use egui::{
    Align2, ColorImage, FontId, Pos2, Rect, RichText, Shape, Stroke, TextureHandle, TextureOptions,
    Vec2,
};

use crate::annotate::FrameKey;
use crate::dataset::Frame;
use crate::detection::Detection;
use crate::geometry::Point;

use super::app::{Repaint, Workbench};
use super::canvas::Transform;
use super::command::Command;
use super::messages::Level;
use super::panels::command_button;
use super::theme;
use super::transfer::PickFor;

use worker::{ActiveRun, Event, FrameOutcome, ModelWorker, Request, Stop};
pub use worker::{
    DECODE_THREAD_NAME, LoadedModel, ModelSource, Prediction, RunCounters, THREAD_NAME,
};

/// Zoom (UI points per image pixel) from which predicted SEPs carry their score as a label.
pub const SCORE_LABEL_MIN_ZOOM: f32 = 1.0;

/// Failures of a sequence run reported one by one in the messages; the rest are counted.
const FAILURES_REPORTED: usize = 3;

/// Predicted SEPs listed in the side panel (the best first).
const SEPS_LISTED: usize = 200;

/// The overlay's colour of each level, unmultiplied RGBA: the theme's colour map, alpha equal
/// to the likelihood so that soil (near 0) stays visible.
pub fn overlay_colors() -> Vec<[u8; 4]> {
    (0..=255u8)
        .map(|l| {
            let [r, g, b] = theme::PREDICTION_MAP
                .eval_continuous(f64::from(l) / 255.0)
                .as_array();
            [r, g, b, l]
        })
        .collect()
}

/// The RGBA bytes of a prediction's overlay.
pub fn colorize(levels: &[u8]) -> Vec<u8> {
    let table = overlay_colors();
    let mut out = Vec::with_capacity(levels.len() * 4);
    for &l in levels {
        out.extend(table.get(usize::from(l)).copied().unwrap_or_default());
    }
    out
}

// ---- State on the UI side ----

/// A sequence run in progress.
pub struct SequenceRun {
    pub sequence: String,
    pub total: usize,
    /// Frames of the sequence left out because they were already predicted by this model.
    pub skipped: usize,
    pub counters: Arc<RunCounters>,
    pub started: Instant,
    /// Failures reported one by one so far.
    reported: usize,
}

impl SequenceRun {
    pub fn done(&self) -> usize {
        self.counters.done.load(Ordering::Relaxed)
    }

    pub fn failed(&self) -> usize {
        self.counters.failed.load(Ordering::Relaxed)
    }

    pub fn is_cancelled(&self) -> bool {
        self.counters.cancel.load(Ordering::Relaxed)
    }

    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            return 1.0;
        }
        self.done() as f32 / self.total as f32
    }
}

/// The model's state in the workbench.
pub struct ModelState {
    worker: ModelWorker,
    repaint: Repaint,
    /// The model in use, once loaded; until then the first run loads the built-in one.
    pub loaded: Option<LoadedModel>,
    /// Model loads asked for and not answered yet.
    loads_pending: usize,
    /// Predictions by model origin, then frame; cleared when the model or the dataset changes.
    predictions: HashMap<String, HashMap<FrameKey, Arc<Prediction>>>,
    /// Frames asked for one by one and not answered yet.
    frames_pending: HashSet<FrameKey>,
    pub run: Option<SequenceRun>,
    /// The outcome of the last sequence run.
    pub outcome: Option<(Level, String)>,
    /// Show the overlay and the predicted SEPs.
    pub show: bool,
    /// Opacity of the likelihood overlay, 0 to 1.
    pub opacity: f32,
    /// The model file typed in the side panel ("Load model…" uses it before any dialog).
    pub path_input: String,
    /// Answers that belong to an older dataset carry an older epoch and are dropped.
    epoch: u64,
    texture: Option<TextureHandle>,
    /// The (model, frame) the texture shows; `None` when it shows nothing current.
    texture_of: Option<(String, FrameKey)>,
    pub last_inference_ms: Option<f64>,
}

impl ModelState {
    pub fn new(repaint: Repaint) -> std::io::Result<Self> {
        Ok(Self {
            worker: ModelWorker::spawn(repaint.clone())?,
            repaint,
            loaded: None,
            loads_pending: 0,
            predictions: HashMap::new(),
            frames_pending: HashSet::new(),
            run: None,
            outcome: None,
            show: true,
            opacity: 0.6,
            path_input: String::new(),
            epoch: 0,
            texture: None,
            texture_of: None,
            last_inference_ms: None,
        })
    }

    /// Whether the model thread has work asked for by the UI.
    pub fn is_busy(&self) -> bool {
        self.loads_pending > 0 || !self.frames_pending.is_empty() || self.run.is_some()
    }

    pub fn is_loading(&self) -> bool {
        self.loads_pending > 0
    }

    /// The prediction of `key` by the model in use.
    pub fn prediction(&self, key: &FrameKey) -> Option<&Arc<Prediction>> {
        let origin = &self.loaded.as_ref()?.origin;
        self.predictions.get(origin)?.get(key)
    }

    /// Frames predicted by the model in use.
    pub fn predicted_frames(&self) -> usize {
        self.loaded
            .as_ref()
            .and_then(|m| self.predictions.get(&m.origin))
            .map_or(0, HashMap::len)
    }

    pub fn is_pending(&self, key: &FrameKey) -> bool {
        self.frames_pending.contains(key)
    }

    /// Forgets every prediction (another dataset is open): answers still in flight are dropped,
    /// a sequence run is cancelled.
    pub fn forget_dataset(&mut self) {
        self.epoch += 1;
        self.predictions.clear();
        self.frames_pending.clear();
        if let Some(run) = self.run.take() {
            run.counters.cancel.store(true, Ordering::Relaxed);
        }
        self.outcome = None;
        self.texture_of = None;
    }

    /// Starts a new model thread after the old one ended: what it held and was asked is gone.
    fn restart(&mut self) -> std::io::Result<()> {
        self.worker = ModelWorker::spawn(self.repaint.clone())?;
        self.loaded = None;
        self.loads_pending = 0;
        self.forget_dataset();
        Ok(())
    }

    /// Stops the sequence run after the frame in flight.
    pub fn cancel_run(&self) {
        if let Some(run) = &self.run {
            run.counters.cancel.store(true, Ordering::Relaxed);
        }
    }
}

impl Workbench {
    // ---- Queries (also used by the tests) ----

    /// The prediction of the frame on screen by the model in use, if it has been run on it.
    pub fn prediction_of_current_frame(&self) -> Option<&Prediction> {
        let key = self.current_key()?;
        self.model.prediction(&key).map(|p| &**p)
    }

    /// The prediction of any frame by the model in use.
    pub fn prediction_of(&self, key: &FrameKey) -> Option<&Prediction> {
        self.model.prediction(key).map(|p| &**p)
    }

    /// The model in use, once loaded.
    pub fn model(&self) -> Option<&LoadedModel> {
        self.model.loaded.as_ref()
    }

    /// Whether a model load, a frame or a sequence run is in progress.
    pub fn is_model_busy(&self) -> bool {
        self.model.is_busy()
    }

    /// The sequence run in progress.
    pub fn model_run(&self) -> Option<&SequenceRun> {
        self.model.run.as_ref()
    }

    /// The outcome of the last sequence run, as the side panel shows it.
    pub fn model_run_outcome(&self) -> Option<&str> {
        self.model.outcome.as_ref().map(|(_, text)| text.as_str())
    }

    /// Frames predicted by the model in use.
    pub fn predicted_frames(&self) -> usize {
        self.model.predicted_frames()
    }

    /// Whether predictions are shown ("Show predictions").
    pub fn predictions_shown(&self) -> bool {
        self.model.show
    }

    /// Whether the likelihood overlay of the frame on screen is drawn.
    pub fn prediction_overlay_on_screen(&self) -> bool {
        self.model.show
            && self.model.opacity > 0.0
            && self.model.texture.is_some()
            && self.current_key().is_some_and(|key| {
                self.model
                    .texture_of
                    .as_ref()
                    .is_some_and(|(_, shown)| *shown == key)
            })
    }

    /// Types `path` into the model file field of the side panel.
    pub fn set_model_path(&mut self, path: &str) {
        path.clone_into(&mut self.model.path_input);
    }

    /// Stops the sequence run after the frame in flight (as its Cancel button does).
    pub fn cancel_model_run(&mut self) {
        self.model.cancel_run();
    }

    // ---- Commands ----

    /// "Run model on frame": the frame on screen, with the loader's image when it has it.
    pub(super) fn run_model_on_frame(&mut self) {
        let Some(doc) = &self.doc else {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        };
        let (s, f) = self.current;
        let Some(sequence) = doc.dataset.sequences.get(s) else {
            return;
        };
        let Some(frame) = sequence.frames.get(f) else {
            return;
        };
        let key = FrameKey::new(sequence.id(), &frame.name);
        let frame = frame.clone();
        if self.model.is_pending(&key) {
            return;
        }
        let image = match self.loader.get(&key) {
            Some(Ok(image)) => Some(image),
            Some(Err(e)) => {
                self.message(Level::Error, format!("Model not run on {key}: {e}"));
                return;
            }
            None => None,
        };
        self.model.show = true;
        let request = Request::Frame {
            epoch: self.model.epoch,
            key: key.clone(),
            frame,
            image,
        };
        if self.model.worker.send(request) {
            self.model.frames_pending.insert(key);
        } else {
            self.message(Level::Error, "The model thread has stopped".into());
        }
    }

    /// "Run model on sequence": every frame of the sequence on screen that the model in use
    /// has not predicted yet.
    pub(super) fn run_model_on_sequence(&mut self) {
        if let Some(run) = &self.model.run {
            let text = format!(
                "The model is already running on {} (cancel it in the Model section first)",
                run.sequence
            );
            self.message(Level::Info, text);
            return;
        }
        let Some(doc) = &self.doc else {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        };
        let Some(sequence) = doc.dataset.sequences.get(self.current.0) else {
            return;
        };
        let id = sequence.id().to_owned();
        let all: Vec<(FrameKey, Frame)> = sequence
            .frames
            .iter()
            .map(|f| (FrameKey::new(&id, &f.name), f.clone()))
            .collect();
        let count = all.len();
        let frames: Vec<(FrameKey, Frame)> = all
            .into_iter()
            .filter(|(key, _)| self.model.prediction(key).is_none())
            .collect();
        let skipped = count - frames.len();
        if frames.is_empty() {
            let model = self
                .model
                .loaded
                .as_ref()
                .map_or("the model", |m| m.origin.as_str());
            let text = format!("Every frame of {id} is already predicted by {model}");
            self.message(Level::Info, text);
            return;
        }
        let counters = Arc::new(RunCounters::default());
        let total = frames.len();
        let request = Request::Sequence(ActiveRun::new(
            self.model.epoch,
            id.clone(),
            frames,
            Arc::clone(&counters),
        ));
        if !self.model.worker.send(request) {
            self.message(Level::Error, "The model thread has stopped".into());
            return;
        }
        self.model.show = true;
        self.model.outcome = None;
        self.model.run = Some(SequenceRun {
            sequence: id,
            total,
            skipped,
            counters,
            started: Instant::now(),
            reported: 0,
        });
    }

    /// "Load model…": the path typed in the side panel, else a file dialog.
    pub(super) fn load_model(&mut self) {
        let typed = self.model.path_input.trim();
        if typed.is_empty() {
            self.pick_path(PickFor::Model, false, "An ONNX model");
        } else {
            let path = PathBuf::from(typed);
            self.use_model(ModelSource::File(path));
        }
    }

    /// "Use built-in model".
    pub(super) fn use_builtin_model(&mut self) {
        if !self.model.is_loading() && self.model.loaded.as_ref().is_some_and(|m| m.builtin) {
            self.message(Level::Info, "Already using the built-in model".into());
            return;
        }
        self.use_model(ModelSource::Builtin);
    }

    /// Asks the model thread to load a model; it replaces the one in use once it loads.
    pub(super) fn use_model(&mut self, source: ModelSource) {
        if self.model.worker.send(Request::Use(source)) {
            self.model.loads_pending += 1;
        } else {
            self.message(Level::Error, "The model thread has stopped".into());
        }
    }

    // ---- Answers of the model thread ----

    pub(super) fn poll_model(&mut self) {
        let (events, ended) = self.model.worker.poll();
        for event in events {
            match event {
                Event::Loaded { model, requested } => self.on_model_loaded(model, requested),
                Event::LoadFailed {
                    what,
                    error,
                    requested,
                } => {
                    if requested {
                        self.model.loads_pending = self.model.loads_pending.saturating_sub(1);
                    }
                    let kept = self
                        .model
                        .loaded
                        .as_ref()
                        .map_or_else(String::new, |m| format!(" (still using {})", m.origin));
                    self.message(
                        Level::Error,
                        format!("Model not loaded from {what}: {error}{kept}"),
                    );
                }
                Event::Frame {
                    epoch,
                    key,
                    outcome,
                    in_run,
                } if epoch == self.model.epoch => self.on_frame_predicted(key, outcome, in_run),
                Event::RunEnded {
                    epoch,
                    sequence,
                    total,
                    stop,
                } if epoch == self.model.epoch => self.on_run_ended(&sequence, total, stop),
                Event::Frame { .. } | Event::RunEnded { .. } => {}
            }
        }
        if ended {
            let text = match self.model.restart() {
                Ok(()) => "The model thread stopped unexpectedly (see the log); a new one loads \
                           the model again on the next run"
                    .to_owned(),
                Err(e) => format!("The model thread stopped unexpectedly and cannot restart: {e}"),
            };
            self.message(Level::Error, text);
        }
    }

    fn on_model_loaded(&mut self, loaded: LoadedModel, requested: bool) {
        if requested {
            self.model.loads_pending = self.model.loads_pending.saturating_sub(1);
        }
        let info = &loaded.info;
        let text = format!(
            "Using {} (loaded in {:.0} ms; input downsampled by {}, stride {}{})",
            loaded.origin,
            loaded.load_ms,
            info.downsample,
            info.stride,
            info.sigma_px
                .map_or_else(String::new, |s| format!(", trained for σ {s} px"))
        );
        self.message(Level::Info, text);
        self.model.predictions.clear();
        self.model.texture_of = None;
        self.model.loaded = Some(loaded);
    }

    fn on_frame_predicted(&mut self, key: FrameKey, outcome: FrameOutcome, in_run: bool) {
        if !in_run {
            self.model.frames_pending.remove(&key);
        }
        match outcome {
            FrameOutcome::Predicted(prediction) => {
                self.model.last_inference_ms = Some(prediction.inference_ms);
                tracing::debug!(
                    frame = %key,
                    ms = prediction.inference_ms,
                    seps = prediction.seps.len(),
                    "frame predicted"
                );
                if self
                    .model
                    .texture_of
                    .as_ref()
                    .is_some_and(|(_, shown)| *shown == key)
                {
                    self.model.texture_of = None;
                }
                self.model
                    .predictions
                    .entry(prediction.origin.clone())
                    .or_default()
                    .insert(key, Arc::new(prediction));
            }
            FrameOutcome::Failed(e) => {
                let report = match &mut self.model.run {
                    Some(run) if in_run => {
                        run.reported += 1;
                        run.reported <= FAILURES_REPORTED
                    }
                    _ => true,
                };
                if report {
                    self.message(Level::Error, format!("Model not run on {key}: {e}"));
                }
            }
            FrameOutcome::NoModel => {}
        }
    }

    fn on_run_ended(&mut self, sequence: &str, total: usize, stop: Option<Stop>) {
        let Some(run) = self.model.run.take() else {
            return;
        };
        if run.sequence != sequence {
            self.model.run = Some(run);
            return;
        }
        let (done, failed) = (run.done(), run.failed());
        let predicted = done - failed.min(done);
        let seconds = run.started.elapsed().as_secs_f64();
        let skipped = if run.skipped > 0 {
            format!("; {} already predicted", run.skipped)
        } else {
            String::new()
        };
        let counts = format!("{predicted} predicted, {failed} failed{skipped}");
        let (level, text) = match stop {
            None => (
                if failed > 0 {
                    Level::Warning
                } else {
                    Level::Info
                },
                format!(
                    "Ran the model on {done} frames of {sequence} in {seconds:.1} s ({counts})"
                ),
            ),
            Some(Stop::Cancelled) => (
                Level::Warning,
                format!(
                    "Cancelled the model run on {sequence} after {done} of {total} frames \
                     ({counts})"
                ),
            ),
            Some(Stop::ModelChanged) => (
                Level::Warning,
                format!(
                    "Stopped the model run on {sequence} after {done} of {total} frames: the \
                     model changed ({counts})"
                ),
            ),
            Some(Stop::NoModel) => (
                Level::Error,
                format!("The model run on {sequence} did not start: no model could be loaded"),
            ),
            Some(Stop::Replaced) => (
                Level::Warning,
                format!("Stopped the model run on {sequence} after {done} of {total} frames"),
            ),
        };
        if failed > FAILURES_REPORTED {
            self.message(
                Level::Error,
                format!(
                    "… and {} more frames of {sequence} failed",
                    failed - FAILURES_REPORTED
                ),
            );
        }
        self.message(level, text.clone());
        self.model.outcome = Some((level, text));
    }

    /// Keeps the overlay texture on the prediction of the frame on screen.
    pub(super) fn update_prediction_overlay(&mut self, ctx: &egui::Context) {
        let Some(key) = self.current_key() else {
            self.model.texture_of = None;
            return;
        };
        let Some(prediction) = self.model.prediction(&key).cloned() else {
            self.model.texture_of = None;
            return;
        };
        if !self.model.show {
            return;
        }
        let wanted = (prediction.origin.clone(), key);
        if self.model.texture_of.as_ref() == Some(&wanted) {
            return;
        }
        let rgba = colorize(&prediction.map_levels);
        let size = [prediction.map_width, prediction.map_height];
        if rgba.len() != size[0] * size[1] * 4 {
            return;
        }
        let image = ColorImage::from_rgba_unmultiplied(size, &rgba);
        let options = TextureOptions {
            magnification: egui::TextureFilter::Nearest,
            minification: egui::TextureFilter::Linear,
            ..TextureOptions::default()
        };
        match &mut self.model.texture {
            Some(texture) => texture.set(image, options),
            None => {
                self.model.texture = Some(ctx.load_texture("prediction", image, options));
            }
        }
        self.model.texture_of = Some(wanted);
    }
}

// ---- Drawing ----

/// The "Model" section of the side panel.
pub(super) fn model_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    ui.heading("Model");
    if app.model.is_loading() {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label("Loading the model…");
        });
    }
    match &app.model.loaded {
        Some(model) => {
            ui.label(RichText::new(&model.origin).strong())
                .on_hover_text(format!(
                    "Input downsampled by {}, padded to a multiple of {}; loaded in {:.0} ms",
                    model.info.downsample, model.info.stride, model.load_ms
                ));
            if !model.info.description.is_empty() {
                ui.label(RichText::new(&model.info.description).weak());
            }
        }
        None => {
            ui.label("The built-in model (loaded on the first run)");
        }
    }
    ui.horizontal_wrapped(|ui| {
        command_button(app, ui, Command::RunModelOnFrame);
        command_button(app, ui, Command::RunModelOnSequence);
    });
    ui.horizontal(|ui| {
        let label = ui.label("Model file");
        ui.add(
            egui::TextEdit::singleline(&mut app.model.path_input)
                .hint_text("an .onnx file")
                .desired_width(120.0),
        )
        .labelled_by(label.id)
        .on_hover_text("Type a model's path and press Load model… (no file dialog needed)");
    });
    ui.horizontal_wrapped(|ui| {
        command_button(app, ui, Command::LoadModel);
        command_button(app, ui, Command::UseBuiltinModel);
    });
    ui.checkbox(&mut app.model.show, Command::TogglePredictions.label())
        .on_hover_text(Command::TogglePredictions.tooltip());
    ui.add(egui::Slider::new(&mut app.model.opacity, 0.0..=1.0).text("Map opacity"));

    run_progress_ui(app, ui);
    if let Some((level, text)) = &app.model.outcome {
        ui.label(RichText::new(text).color(theme::level_color(*level)));
    }

    let key = app.current_key();
    if key.as_ref().is_some_and(|k| app.model.is_pending(k)) {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label("Running the model on this frame…");
        });
    }
    match app.prediction_of_current_frame() {
        Some(prediction) => {
            let n = prediction.seps.len();
            ui.label(format!(
                "{n} predicted SEP{}",
                if n == 1 { "" } else { "s" }
            ));
            ui.label(format!("Inference {:.0} ms", prediction.inference_ms))
                .on_hover_text(
                    "Downsampling, network and SEP extraction of this frame, without decoding",
                );
            let mut seps: Vec<&Detection> = prediction.seps.iter().collect();
            seps.sort_by(|a, b| b.score.total_cmp(&a.score));
            egui::CollapsingHeader::new("Predicted SEPs")
                .id_salt("predicted_seps")
                .default_open(false)
                .show(ui, |ui| {
                    for sep in seps.iter().take(SEPS_LISTED) {
                        ui.label(
                            RichText::new(format!(
                                "({:.1}, {:.1}) score {:.2}",
                                sep.position.x, sep.position.y, sep.score
                            ))
                            .color(theme::PREDICTION),
                        );
                    }
                    if seps.len() > SEPS_LISTED {
                        ui.label(format!("… and {} more", seps.len() - SEPS_LISTED));
                    }
                });
        }
        None => {
            ui.label("No prediction for this frame");
            if let Some(ms) = app.model.last_inference_ms {
                ui.label(format!("Last inference {ms:.0} ms"));
            }
        }
    }
    ui.separator();
}

fn run_progress_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let Some(run) = &app.model.run else {
        return;
    };
    let (done, total, failed) = (run.done(), run.total, run.failed());
    let elapsed = run.started.elapsed().as_secs_f64();
    let rate = if elapsed > 0.0 {
        done as f64 / elapsed
    } else {
        0.0
    };
    let left = if rate > 0.0 && done < total {
        format!(", {:.0} s left", (total - done) as f64 / rate)
    } else {
        String::new()
    };
    let failures = if failed > 0 {
        format!(", {failed} failed")
    } else {
        String::new()
    };
    ui.label(format!("Running the model on {}", run.sequence));
    ui.add(
        egui::ProgressBar::new(run.fraction())
            .text(format!("{done} / {total} frames{failures}{left}")),
    );
    let stopping = run.is_cancelled();
    let cancel = ui
        .add_enabled(
            !stopping,
            egui::Button::new(if stopping {
                "Stopping…"
            } else {
                "Cancel run"
            }),
        )
        .on_hover_text("Stop after the frame in flight; what is predicted stays")
        .clicked();
    if cancel {
        app.actions.push(super::actions::Action::CancelModelRun);
    }
}

/// The likelihood overlay of the frame on screen, over `[0, w·k] × [0, h·k]` of the image.
pub(super) fn paint_overlay(app: &Workbench, painter: &egui::Painter, t: &Transform) {
    if !app.prediction_overlay_on_screen() {
        return;
    }
    let (Some(texture), Some(prediction)) = (&app.model.texture, app.prediction_of_current_frame())
    else {
        return;
    };
    let (w, h) = prediction.extent_in_image();
    let rect = Rect::from_min_max(
        t.ui_from_image(Point::new(0.0, 0.0)),
        t.ui_from_image(Point::new(w, h)),
    );
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    let alpha = (app.model.opacity.clamp(0.0, 1.0) * 255.0).round() as u8;
    painter.image(
        texture.id(),
        rect,
        uv,
        egui::Color32::from_white_alpha(alpha),
    );
    let raise = if app.mode == super::view::ViewMode::Ndvi {
        64.0
    } else {
        0.0
    };
    likelihood_legend(painter, painter.clip_rect(), raise);
}

/// The predicted SEPs: hollow diamonds (annotations are dots), scores when zoomed in.
pub(super) fn paint_seps(app: &Workbench, painter: &egui::Painter, t: &Transform) {
    if !app.model.show {
        return;
    }
    let Some(prediction) = app.prediction_of_current_frame() else {
        return;
    };
    let clip = painter.clip_rect().expand(20.0);
    let outline = Stroke::new(4.0, theme::MARKER_OUTLINE);
    let stroke = Stroke::new(2.0, theme::PREDICTION);
    let labels = t.zoom >= SCORE_LABEL_MIN_ZOOM;
    let r = 8.0;
    for sep in &prediction.seps {
        let c = t.ui_from_image(sep.position);
        if !clip.contains(c) {
            continue;
        }
        let diamond = vec![
            c + Vec2::new(0.0, -r),
            c + Vec2::new(r, 0.0),
            c + Vec2::new(0.0, r),
            c + Vec2::new(-r, 0.0),
        ];
        painter.add(Shape::closed_line(diamond.clone(), outline));
        painter.add(Shape::closed_line(diamond, stroke));
        if labels {
            let text = format!("{:.2}", sep.score);
            let at = c + Vec2::new(r + 2.0, r + 2.0);
            let font = FontId::proportional(12.0);
            painter.text(
                at + Vec2::splat(1.0),
                Align2::LEFT_TOP,
                &text,
                font.clone(),
                theme::MARKER_OUTLINE,
            );
            painter.text(at, Align2::LEFT_TOP, &text, font, theme::PREDICTION);
        }
    }
}

/// The colour bar of the likelihood overlay, bottom right of the canvas (raised by `raise`
/// points above another legend).
fn likelihood_legend(painter: &egui::Painter, rect: Rect, raise: f32) {
    let colors = overlay_colors();
    crate::gui::panels::colour_bar_legend(
        painter,
        rect,
        raise,
        |t| {
            let index = (t * 255.0).round() as usize;
            let [r, g, b, _] = colors.get(index).copied().unwrap_or_default();
            [r, g, b]
        },
        &[(0.0, "0"), (1.0, "1")],
        "Predicted likelihood (transparent at 0)",
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::{FramePrediction, Network};
    use ndarray::Array2;

    #[test]
    fn the_network_can_be_shared_between_threads() {
        fn shareable<T: Send + Sync>() {}
        shareable::<Network>();
    }

    #[test]
    fn a_prediction_covers_the_frame_at_the_map_s_downsampling() {
        let mut map = Array2::<f32>::zeros((3, 4));
        map[[1, 2]] = 1.0;
        map[[2, 3]] = 0.5;
        map[[0, 0]] = f32::NAN;
        let prediction = Prediction::new(
            "m",
            FramePrediction {
                map,
                downsample: 2,
                seps: Vec::new(),
            },
            1.0,
        );
        assert_eq!(prediction.extent_in_image(), (8.0, 6.0));
        assert_eq!(prediction.map_levels.len(), 12);
        // Map pixel (row 1, col 2) covers full-res x in [4, 6), y in [2, 4).
        assert_eq!(prediction.likelihood_at(Point::new(4.0, 2.0)), Some(1.0));
        assert_eq!(prediction.likelihood_at(Point::new(5.99, 3.99)), Some(1.0));
        assert_eq!(prediction.likelihood_at(Point::new(6.0, 3.0)), Some(0.0));
        assert_eq!(
            prediction.likelihood_at(Point::new(7.5, 5.5)),
            Some(128.0 / 255.0)
        );
        assert_eq!(prediction.likelihood_at(Point::new(0.5, 0.5)), Some(0.0));
        assert_eq!(prediction.likelihood_at(Point::new(8.0, 1.0)), None);
        assert_eq!(prediction.likelihood_at(Point::new(-0.1, 1.0)), None);
    }

    #[test]
    fn overlay_alpha_rises_with_the_likelihood() {
        let rgba = colorize(&[0, 128, 255]);
        assert_eq!(rgba.len(), 12);
        assert_eq!((rgba[3], rgba[7], rgba[11]), (0, 128, 255));
        assert_ne!(rgba[0..3], rgba[8..11], "the colour changes along the map");
    }
}
