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

use egui::{ColorImage, TextureHandle, TextureOptions};

use crate::annotate::FrameKey;
use crate::dataset::Frame;

use super::app::{Repaint, Workbench};
use super::messages::Level;
use super::theme;
use super::transfer::PickFor;

mod ui;
pub(super) use ui::{model_ui, paint_overlay, paint_seps};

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
    /// Grows with every change to the predictions held ([`Self::revision`]).
    revision: u64,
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
            revision: 0,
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

    /// Every prediction of the model in use, by frame.
    pub fn predictions_in_use(&self) -> Option<&HashMap<FrameKey, Arc<Prediction>>> {
        self.predictions.get(&self.loaded.as_ref()?.origin)
    }

    /// A number that grows with every change to the predictions held or the model in use.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    pub fn is_pending(&self, key: &FrameKey) -> bool {
        self.frames_pending.contains(key)
    }

    /// Forgets every prediction (another dataset is open): answers still in flight are dropped,
    /// a sequence run is cancelled.
    pub fn forget_dataset(&mut self) {
        self.epoch += 1;
        self.revision += 1;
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
        self.model.revision += 1;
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
                self.model.revision += 1;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Point;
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
