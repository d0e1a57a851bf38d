//! "Run model" from the workbench: the requests to the model thread (a frame, a sequence, another
//! model) and what its events do to the state (predictions kept, messages, the run's outcome).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use crate::annotate::FrameKey;
use crate::dataset::Frame;
use crate::predictions::cache::InputStamp;

use super::super::app::Workbench;
use super::super::messages::Level;
use super::super::transfer::PickFor;
use super::worker::{ActiveRun, Event, FrameOutcome, Request, Stop};
use super::{FAILURES_REPORTED, LoadedModel, ModelSource, RunCounters, SequenceRun};

impl Workbench {
    /// "Run model on frame": the frame on screen, with the loader's image when it has it.
    pub(in crate::gui) fn run_model_on_frame(&mut self) {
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
        // Files replaced since they were decoded: the worker reads them itself.
        let replaced = self.recheck_images(&key, &frame);
        let image = match self.loader.get(&key).filter(|_| !replaced) {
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
            cache_root: self.prediction_cache_root(),
        };
        if self.model.worker.send(request) {
            self.model.frames_pending.insert(key);
        } else {
            self.message(Level::Error, "The model thread has stopped".into());
        }
    }

    /// "Run model on sequence": every frame of the sequence on screen that the model in use
    /// has not predicted yet.
    pub(in crate::gui) fn run_model_on_sequence(&mut self) {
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
        // A frame predicted from files that were replaced since is predicted again.
        let replaced: Vec<FrameKey> = all
            .iter()
            .filter(|(key, frame)| {
                self.model
                    .prediction(key)
                    .and_then(|p| p.input.as_ref())
                    .is_some_and(|stamp| InputStamp::of(frame).ok().as_ref() != Some(stamp))
            })
            .map(|(key, _)| key.clone())
            .collect();
        for key in &replaced {
            self.model.forget_frame(key);
        }
        if let Some(first) = replaced.first() {
            self.message(
                Level::Info,
                format!(
                    "{} frame(s) of {id} changed on disk since the model ran on them (first \
                     {first}): they are predicted again",
                    replaced.len()
                ),
            );
        }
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
            self.prediction_cache_root(),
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

    /// The dataset whose prediction cache the model thread reads and writes: the one open,
    /// unless its layout is one stemmark only reads (plantcentroids).
    fn prediction_cache_root(&self) -> Option<PathBuf> {
        let doc = self.doc.as_ref()?;
        (!doc.dataset.is_read_only()).then(|| doc.dataset.root.clone())
    }

    /// "Load model…": the path typed in the side panel, else a file dialog.
    pub(in crate::gui) fn load_model(&mut self) {
        let typed = self.model.path_input.trim();
        if typed.is_empty() {
            self.pick_path(PickFor::Model, false, "An ONNX model");
        } else {
            let path = PathBuf::from(typed);
            self.use_model(ModelSource::File(path));
        }
    }

    /// "Use built-in model".
    pub(in crate::gui) fn use_builtin_model(&mut self) {
        if !self.model.is_loading() && self.model.loaded.as_ref().is_some_and(|m| m.builtin) {
            self.message(Level::Info, "Already using the built-in model".into());
            return;
        }
        self.use_model(ModelSource::Builtin);
    }

    /// Asks the model thread to load a model; it replaces the one in use once it loads.
    pub(in crate::gui) fn use_model(&mut self, source: ModelSource) {
        if self.model.worker.send(Request::Use(source)) {
            self.model.loads_pending += 1;
        } else {
            self.message(Level::Error, "The model thread has stopped".into());
        }
    }

    // ---- Answers of the model thread ----

    pub(in crate::gui) fn poll_model(&mut self) {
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
                    from_cache,
                } if epoch == self.model.epoch => {
                    self.on_frame_predicted(key, outcome, in_run, from_cache);
                }
                Event::CacheNotWritten(error) => self.message(
                    Level::Warning,
                    format!("Predictions are not kept for the next session: {error}"),
                ),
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
        self.model.note_worker_busy();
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
        self.model.from_cache.clear();
        self.model.texture_of = None;
        self.model.loaded = Some(loaded);
        self.model.revision += 1;
    }

    fn on_frame_predicted(
        &mut self,
        key: FrameKey,
        outcome: FrameOutcome,
        in_run: bool,
        from_cache: bool,
    ) {
        if !in_run {
            self.model.frames_pending.remove(&key);
        }
        match outcome {
            FrameOutcome::Predicted(prediction) => {
                if from_cache {
                    self.model.counts.from_cache += 1;
                    self.model.from_cache.insert(key.clone());
                } else {
                    self.model.counts.inferred += 1;
                    self.model.from_cache.remove(&key);
                    self.model.last_inference_ms = Some(prediction.inference_ms);
                }
                tracing::debug!(
                    frame = %key,
                    ms = prediction.inference_ms,
                    seps = prediction.seps.len(),
                    from_cache,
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
                    .insert(key, Arc::new(*prediction));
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
        let cached = run
            .counters
            .from_cache
            .load(std::sync::atomic::Ordering::Relaxed);
        let cached = if cached > 0 {
            format!("; {cached} read from the cache")
        } else {
            String::new()
        };
        let counts = format!("{predicted} predicted, {failed} failed{cached}{skipped}");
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
}
