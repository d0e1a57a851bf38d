//! The model in the workbench (DESIGN §6): "Run model" on the frame on screen and on its
//! sequence, on the model thread ([`worker`]), which loads the model once (lazily: the built-in
//! one, unless another was loaded) and keeps it. Predictions are held in memory per (model,
//! sequence, frame), shown over the frame as a likelihood overlay with the predicted SEPs, and
//! forgotten when the model or the dataset changes.

mod run;
mod ui;
mod worker;

pub(in crate::gui) use ui::likelihood_legend;

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use egui::{ColorImage, TextureHandle, TextureOptions};

use crate::annotate::FrameKey;

use super::app::Workbench;
use super::jobs::{JobSummary, Repaint};
use super::messages::Level;
use super::theme;

pub(super) use ui::{model_ui, paint_overlay, paint_seps};

use worker::ModelWorker;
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
    colorize_to(levels, u8::MAX)
}

/// The RGBA bytes of a prediction's overlay with the colour map spread over levels 0 to `top`
/// (a map whose peaks reach 0.3 then uses every colour, and is no faint haze).
pub fn colorize_to(levels: &[u8], top: u8) -> Vec<u8> {
    let table = overlay_colors();
    let top = u32::from(top.max(1));
    let mut out = Vec::with_capacity(levels.len() * 4);
    for &l in levels {
        let index = (u32::from(l) * 255 / top).min(255) as usize;
        out.extend(table.get(index).copied().unwrap_or_default());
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

/// Frames predicted in this session, by where their prediction came from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PredictionCounts {
    /// Run through the network.
    pub inferred: usize,
    /// Read from the dataset's prediction cache.
    pub from_cache: usize,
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
    /// Frames of the model in use whose prediction was read from the cache.
    from_cache: HashSet<FrameKey>,
    /// Every frame predicted since the workbench started.
    counts: PredictionCounts,
    pub run: Option<SequenceRun>,
    /// Since when the model thread has had a load or single frames to do (checked once a frame).
    busy_since: Option<Instant>,
    /// The outcome of the last sequence run.
    pub outcome: Option<(Level, String)>,
    /// Show the overlay and the predicted SEPs.
    pub show: bool,
    /// Opacity of the likelihood overlay, 0 to 1.
    pub opacity: f32,
    /// Spread the overlay's colours from 0 to the map's maximum instead of 0 to 1.
    pub fit_colours: bool,
    /// The model file typed in the side panel ("Load model…" uses it before any dialog).
    pub path_input: String,
    /// Answers that belong to an older dataset carry an older epoch and are dropped.
    epoch: u64,
    texture: Option<TextureHandle>,
    /// The (model, frame) the texture shows; `None` when it shows nothing current.
    texture_of: Option<(String, FrameKey)>,
    /// Whether the texture's colours fit its map, and the map level its colour map tops out at
    /// (255: the fixed range 0 to 1).
    texture_fit: (bool, u8),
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
            from_cache: HashSet::new(),
            counts: PredictionCounts::default(),
            run: None,
            busy_since: None,
            outcome: None,
            show: true,
            opacity: 0.6,
            fit_colours: false,
            path_input: String::new(),
            epoch: 0,
            texture: None,
            texture_of: None,
            texture_fit: (false, u8::MAX),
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

    /// Keeps when the model thread started on the loads and single frames it has now.
    pub(super) fn note_worker_busy(&mut self) {
        if self.loads_pending > 0 || !self.frames_pending.is_empty() {
            self.busy_since.get_or_insert_with(Instant::now);
        } else {
            self.busy_since = None;
        }
    }

    /// What the long-lived model thread is doing, as the status bar lists it: loading a model,
    /// predicting single frames, or running on a sequence.
    pub fn worker_jobs(&self) -> Vec<JobSummary> {
        let seconds = self.busy_since.map_or(0.0, |t| t.elapsed().as_secs_f64());
        let mut jobs = Vec::new();
        if self.loads_pending > 0 {
            jobs.push(JobSummary {
                name: "Loading the model".to_owned(),
                fraction: None,
                seconds,
            });
        }
        if !self.frames_pending.is_empty() {
            let frames = super::messages::count(self.frames_pending.len(), "frame", "frames");
            jobs.push(JobSummary {
                name: format!("Model on {frames}"),
                fraction: None,
                seconds,
            });
        }
        if let Some(run) = &self.run {
            jobs.push(JobSummary {
                name: format!("Model on {}", run.sequence),
                fraction: Some(run.fraction()),
                seconds: run.started.elapsed().as_secs_f64(),
            });
        }
        jobs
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
        self.from_cache.clear();
        self.frames_pending.clear();
        if let Some(run) = self.run.take() {
            run.counters.cancel.store(true, Ordering::Relaxed);
        }
        self.outcome = None;
        self.texture_of = None;
    }

    /// Every model's prediction of one frame.
    pub fn predictions_of_frame<'a>(
        &'a self,
        key: &'a FrameKey,
    ) -> impl Iterator<Item = &'a Arc<Prediction>> + 'a {
        self.predictions
            .values()
            .filter_map(move |frames| frames.get(key))
    }

    /// Forgets every model's prediction of one frame (its files changed on disk).
    pub fn forget_frame(&mut self, key: &FrameKey) {
        for frames in self.predictions.values_mut() {
            frames.remove(key);
        }
        self.from_cache.remove(key);
        if self
            .texture_of
            .as_ref()
            .is_some_and(|(_, shown)| shown == key)
        {
            self.texture_of = None;
        }
        self.revision += 1;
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

    /// Frames predicted since the workbench started: inferred, and read from the cache.
    pub fn prediction_counts(&self) -> PredictionCounts {
        self.model.counts
    }

    /// Whether the prediction of `key` by the model in use was read from the cache.
    pub fn prediction_from_cache(&self, key: &FrameKey) -> bool {
        self.model.from_cache.contains(key) && self.model.prediction(key).is_some()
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
}

impl Workbench {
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
        let fit = self.model.fit_colours;
        if self.model.texture_of.as_ref() == Some(&wanted) && self.model.texture_fit.0 == fit {
            return;
        }
        // The map's maximum, only when the texture is made again (not every UI frame).
        let top = if fit {
            prediction
                .map_levels
                .iter()
                .copied()
                .max()
                .unwrap_or(u8::MAX)
        } else {
            u8::MAX
        };
        let rgba = colorize_to(&prediction.map_levels, top);
        let size = [prediction.map_width, prediction.map_height];
        if rgba.len() != size[0] * size[1] * 4 {
            return;
        }
        let image = super::view::fit_texture(
            ColorImage::from_rgba_unmultiplied(size, &rgba),
            ctx.input(|i| i.max_texture_side),
        );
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
        self.model.texture_fit = (fit, top);
    }

    /// The likelihood the overlay's colour map ends at: 1, or the map's maximum when the
    /// colours fit the map.
    pub fn prediction_overlay_top(&self) -> f32 {
        f32::from(self.model.texture_fit.1) / 255.0
    }
}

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
            None,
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
