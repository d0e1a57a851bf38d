//! The model thread: it loads a model once and keeps it (the built-in one on first use, unless
//! another was asked for), predicts the frames it is sent, and runs a sequence frame by frame,
//! reading its requests between frames, so that a frame asked for meanwhile comes first, a
//! cancel stops the run after the frame in flight, and a newly loaded model ends it before the
//! next frame. A helper thread decodes the run's next frame while the network runs on this one.
//! The network never leaves this thread. Frames are read from and written to the dataset's
//! prediction cache ([`cache`]) when the request names the dataset.

mod cache;

use std::path::PathBuf;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::time::Instant;

use crate::annotate::FrameKey;
use crate::dataset::{Frame, FrameImage, load_frame_image};
use crate::detection::Detection;
use crate::geometry::Point;
use crate::network::{FramePrediction, ModelInfo, Network, NetworkError};
use crate::predictions::cache::{InputStamp, ModelKey};

pub(super) use cache::Ahead;

use crate::gui::jobs::Repaint;
use crate::gui::jobs::ServingThread;
use crate::gui::loader::LoadResult;

/// Name of the model thread.
pub const THREAD_NAME: &str = "stemmark-model";
/// Name of the thread that decodes the frames of a sequence run ahead of the network.
pub const DECODE_THREAD_NAME: &str = "stemmark-model-decode";

/// Where a model comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelSource {
    Builtin,
    File(PathBuf),
}

impl ModelSource {
    /// How messages name it (what [`Network::origin`] will say once it is loaded).
    pub fn describe(&self) -> String {
        match self {
            Self::Builtin => crate::network::BUILTIN_ORIGIN.to_owned(),
            Self::File(path) => path.display().to_string(),
        }
    }
}

/// The model in use.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedModel {
    /// A path, or "the built-in model" ([`Network::origin`]).
    pub origin: String,
    pub info: ModelInfo,
    /// Time to read, check and trial-run it.
    pub load_ms: f64,
    pub builtin: bool,
    /// What runs it: "tract", or onnxruntime and its library ([`Network::engine`]).
    pub engine: String,
    /// Its key in the prediction cache ([`ModelKey`]): its folder there.
    pub cache_key: String,
    /// The score cut-off of its card, where it has one.
    pub score_cut_off: Option<crate::network::ScoreCutOff>,
}

/// One frame's prediction as the workbench keeps it.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// The model that made it ([`LoadedModel::origin`]).
    pub origin: String,
    /// SEPs in full-resolution pixels, as extracted from the float map (DESIGN §4.3).
    pub seps: Vec<Detection>,
    /// Factor from the full-resolution frame to the map.
    pub downsample: u32,
    pub map_width: usize,
    pub map_height: usize,
    /// The likelihood map quantised to 256 levels (round(v × 255), v clamped to [0, 1]),
    /// row-major: what the overlay shows, at a quarter of the memory of the float map, so that
    /// a whole sequence's maps stay in memory.
    pub map_levels: Vec<u8>,
    /// Time of the inference alone (downsampling, network, extraction), without decoding.
    pub inference_ms: f64,
    /// The stamp the frame's files had when they were read for it (`None`: unknown), so that a
    /// prediction of files replaced since is not taken for theirs.
    pub input: Option<InputStamp>,
}

impl Prediction {
    pub(super) fn new(
        origin: &str,
        prediction: FramePrediction,
        inference_ms: f64,
        input: Option<InputStamp>,
    ) -> Self {
        let (map_height, map_width) = prediction.map.dim();
        let map_levels = prediction.map.iter().map(|&v| level(v)).collect();
        Self {
            origin: origin.to_owned(),
            seps: prediction.seps,
            downsample: prediction.downsample.max(1),
            map_width,
            map_height,
            map_levels,
            inference_ms,
            input,
        }
    }

    /// The part of the frame the map covers, in full-resolution pixels: map pixel (i, j)
    /// covers [j·k, (j+1)·k) × [i·k, (i+1)·k) (DESIGN §2), so the map spans [0, w·k] × [0, h·k].
    pub fn extent_in_image(&self) -> (f64, f64) {
        let k = f64::from(self.downsample);
        (self.map_width as f64 * k, self.map_height as f64 * k)
    }

    /// The likelihood (to 1/255) at a full-resolution image point; `None` outside the map.
    pub fn likelihood_at(&self, pos_in_image: Point) -> Option<f32> {
        let k = f64::from(self.downsample);
        if !(pos_in_image.x >= 0.0 && pos_in_image.y >= 0.0) {
            return None;
        }
        let (col, row) = (
            (pos_in_image.x / k).floor() as usize,
            (pos_in_image.y / k).floor() as usize,
        );
        if col >= self.map_width || row >= self.map_height {
            return None;
        }
        let v = self.map_levels.get(row * self.map_width + col)?;
        Some(f32::from(*v) / 255.0)
    }
}

/// A likelihood as one of 256 levels.
fn level(v: f32) -> u8 {
    if v.is_nan() {
        return 0;
    }
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// What became of a frame the worker was asked to predict.
#[derive(Clone, Debug)]
pub(super) enum FrameOutcome {
    Predicted(Box<Prediction>),
    /// The frame could not be decoded or run; the text names the file or says why.
    Failed(String),
    /// No model could be loaded (reported by its own event).
    NoModel,
}

/// Counters shared by a sequence run and the UI.
#[derive(Debug, Default)]
pub struct RunCounters {
    /// Frames attempted so far.
    pub done: AtomicUsize,
    pub failed: AtomicUsize,
    /// Frames read from the prediction cache instead of inferred.
    pub from_cache: AtomicUsize,
    pub cancel: AtomicBool,
}

/// Why a sequence run ended before its last frame.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Stop {
    Cancelled,
    ModelChanged,
    NoModel,
    Replaced,
}

pub(super) enum Request {
    Use(ModelSource),
    Frame {
        epoch: u64,
        key: FrameKey,
        frame: Frame,
        /// The decoded frame when the loader already has it.
        image: Option<Arc<FrameImage>>,
        /// The dataset whose prediction cache to use (`None`: none).
        cache_root: Option<PathBuf>,
    },
    Sequence(ActiveRun),
}

pub(super) struct ActiveRun {
    epoch: u64,
    sequence: String,
    frames: Vec<(FrameKey, Frame)>,
    next: usize,
    counters: Arc<RunCounters>,
    /// The dataset whose prediction cache to use (`None`: none).
    cache_root: Option<PathBuf>,
    /// The frames read or decoded ahead, in order (`None`: done by the model thread itself).
    decoded: Option<Receiver<Ahead>>,
}

impl ActiveRun {
    /// A run over `frames` of `sequence`, reporting through `counters`; its answers carry
    /// `epoch`; with `cache_root`, frames are read from and stored in that dataset's cache.
    pub(super) fn new(
        epoch: u64,
        sequence: String,
        frames: Vec<(FrameKey, Frame)>,
        counters: Arc<RunCounters>,
        cache_root: Option<PathBuf>,
    ) -> Self {
        Self {
            epoch,
            sequence,
            frames,
            next: 0,
            counters,
            cache_root,
            decoded: None,
        }
    }

    /// Starts reading (from `cache`) or decoding the frames ahead on a helper thread that holds
    /// at most one frame waiting; it stops when the run is dropped.
    fn decode_ahead(&mut self, cache: Option<crate::predictions::cache::PredictionCache>) {
        let frames: Vec<Frame> = self.frames.iter().map(|(_, f)| f.clone()).collect();
        let sequence = self.sequence.clone();
        let (tx, rx) = mpsc::sync_channel(1);
        let spawned = std::thread::Builder::new()
            .name(DECODE_THREAD_NAME.to_owned())
            .spawn(move || cache::read_ahead(&sequence, &frames, cache.as_ref(), &tx));
        if spawned.is_ok() {
            self.decoded = Some(rx);
        }
    }

    /// The next frame from the helper thread, if it has one.
    fn next_image(&mut self) -> Option<Ahead> {
        let received = self.decoded.as_ref()?.recv();
        match received {
            Ok(image) => Some(image),
            Err(_) => {
                // The helper ended early: decode the rest here.
                self.decoded = None;
                None
            }
        }
    }
}

pub(super) enum Event {
    /// `requested`: the UI asked for this load (else the first run loaded the built-in model).
    Loaded { model: LoadedModel, requested: bool },
    LoadFailed {
        what: String,
        error: String,
        requested: bool,
    },
    Frame {
        epoch: u64,
        key: FrameKey,
        outcome: FrameOutcome,
        in_run: bool,
        /// Read from the prediction cache, not inferred.
        from_cache: bool,
    },
    /// A prediction could not be stored in the cache (said once per model thread).
    CacheNotWritten(String),
    RunEnded {
        epoch: u64,
        sequence: String,
        total: usize,
        stop: Option<Stop>,
    },
}

/// Runs `f`, turning its error into the message the user sees, and a panic inside the inference
/// engine (a model it cannot handle) into an error rather than the end of the model thread.
fn guarded<T>(what: &str, f: impl FnOnce() -> Result<T, NetworkError>) -> Result<T, String> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(result) => result.map_err(|e| e.to_string()),
        Err(payload) => {
            let reason = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no reason given".to_owned());
            Err(format!(
                "the inference engine failed while {what} ({reason})"
            ))
        }
    }
}

/// The model thread's state: the network lives on this thread only.
struct Worker {
    network: Option<Network>,
    /// The cache key of `network`.
    key: Option<ModelKey>,
    /// [`Event::CacheNotWritten`] was sent.
    cache_warned: bool,
    events: Sender<Event>,
    repaint: Repaint,
}

impl Worker {
    fn send(&self, event: Event) {
        let _ = self.events.send(event);
        self.repaint.request();
    }

    /// Loads a model; on success it replaces the one in use, on failure the old one stays.
    fn use_model(&mut self, source: &ModelSource, requested: bool) -> bool {
        let started = Instant::now();
        match guarded("loading the model", || cache::load_keyed(source)) {
            Ok((network, key)) => {
                let loaded = LoadedModel {
                    origin: network.origin().to_owned(),
                    info: network.info().clone(),
                    load_ms: started.elapsed().as_secs_f64() * 1e3,
                    builtin: *source == ModelSource::Builtin,
                    engine: network.engine(),
                    cache_key: key.as_str().to_owned(),
                    score_cut_off: network.score_cut_off().cloned(),
                };
                tracing::info!(model = %loaded.origin, ms = loaded.load_ms, "model loaded");
                self.network = Some(network);
                self.key = Some(key);
                self.send(Event::Loaded {
                    model: loaded,
                    requested,
                });
                true
            }
            Err(error) => {
                self.send(Event::LoadFailed {
                    what: source.describe(),
                    error,
                    requested,
                });
                false
            }
        }
    }

    /// The model in use, loading the built-in one on first use.
    fn network(&mut self) -> Option<&Network> {
        if self.network.is_none() {
            self.use_model(&ModelSource::Builtin, false);
        }
        self.network.as_ref()
    }

    /// Infers a frame from its decoded image, or decodes it here when `image` is `None`;
    /// returns the prediction and the time of the inference alone.
    fn infer(
        &mut self,
        frame: &Frame,
        image: Option<LoadResult>,
    ) -> Result<(FramePrediction, f64), FrameOutcome> {
        let Some(network) = self.network() else {
            return Err(FrameOutcome::NoModel);
        };
        let image = match image {
            Some(Ok(image)) => image,
            Some(Err(e)) => return Err(FrameOutcome::Failed(e)),
            None => match load_frame_image(frame) {
                Ok(image) => Arc::new(image),
                Err(e) => return Err(FrameOutcome::Failed(e.to_string())),
            },
        };
        let started = Instant::now();
        match guarded("running the model", || network.predict_frame(&image)) {
            Ok(prediction) => Ok((prediction, started.elapsed().as_secs_f64() * 1e3)),
            Err(e) => Err(FrameOutcome::Failed(e)),
        }
    }

    fn end_run(&self, run: ActiveRun, stop: Option<Stop>) {
        self.send(Event::RunEnded {
            epoch: run.epoch,
            sequence: run.sequence,
            total: run.frames.len(),
            stop,
        });
    }

    fn serve(mut self, requests: &Receiver<Request>) {
        let mut run: Option<ActiveRun> = None;
        loop {
            // Block only when there is nothing to do; between the frames of a run, look.
            let request = if run.is_some() {
                match requests.try_recv() {
                    Ok(request) => Some(request),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return,
                }
            } else {
                match requests.recv() {
                    Ok(request) => Some(request),
                    Err(_) => return,
                }
            };
            match request {
                Some(Request::Use(source)) => {
                    if self.use_model(&source, true)
                        && let Some(active) = run.take()
                    {
                        self.end_run(active, Some(Stop::ModelChanged));
                    }
                }
                Some(Request::Frame {
                    epoch,
                    key,
                    frame,
                    image,
                    cache_root,
                }) => {
                    let (outcome, from_cache) =
                        self.predict_frame(&key.sequence, &frame, cache_root.as_deref(), image);
                    self.send(Event::Frame {
                        epoch,
                        key,
                        outcome,
                        in_run: false,
                        from_cache,
                    });
                }
                Some(Request::Sequence(mut new_run)) => {
                    if let Some(active) = run.take() {
                        self.end_run(active, Some(Stop::Replaced));
                    }
                    if self.network().is_some() {
                        new_run.decode_ahead(self.cache(new_run.cache_root.as_deref()));
                        run = Some(new_run);
                    } else {
                        self.end_run(new_run, Some(Stop::NoModel));
                    }
                }
                None => {}
            }
            let Some(mut active) = run.take() else {
                continue;
            };
            if active.counters.cancel.load(Ordering::Relaxed) {
                self.end_run(active, Some(Stop::Cancelled));
                continue;
            }
            let Some((key, frame)) = active.frames.get(active.next).cloned() else {
                self.end_run(active, None);
                continue;
            };
            let root = active.cache_root.clone();
            let (outcome, from_cache) = match active.next_image() {
                Some(ahead) => {
                    let cache = self.cache(root.as_deref());
                    self.predict_ahead(&active.sequence, &frame, cache.as_ref(), ahead)
                }
                None => self.predict_frame(&active.sequence, &frame, root.as_deref(), None),
            };
            if !matches!(outcome, FrameOutcome::Predicted(_)) {
                active.counters.failed.fetch_add(1, Ordering::Relaxed);
            }
            if from_cache {
                active.counters.from_cache.fetch_add(1, Ordering::Relaxed);
            }
            active.counters.done.fetch_add(1, Ordering::Relaxed);
            active.next += 1;
            self.send(Event::Frame {
                epoch: active.epoch,
                key,
                outcome,
                in_run: true,
                from_cache,
            });
            if active.next >= active.frames.len() {
                self.end_run(active, None);
            } else {
                run = Some(active);
            }
        }
    }
}

/// The handle of the model thread.
pub struct ModelWorker {
    /// Closing the window ends a sequence run after the frame in flight: dropping this closes
    /// the requests and joins the thread (declared before `events`, so it is dropped first).
    thread: ServingThread<Request>,
    events: Receiver<Event>,
}

impl ModelWorker {
    /// Starts the thread (it loads nothing until asked).
    pub fn spawn(repaint: Repaint) -> std::io::Result<Self> {
        let (events_tx, events) = mpsc::channel();
        let thread = ServingThread::spawn(THREAD_NAME, move |request_rx: Receiver<Request>| {
            let worker = Worker {
                network: None,
                key: None,
                cache_warned: false,
                events: events_tx,
                repaint,
            };
            worker.serve(&request_rx);
        })?;
        Ok(Self { thread, events })
    }

    pub(super) fn send(&self, request: Request) -> bool {
        self.thread.send(request)
    }

    /// The answers since the last poll, and whether the thread has ended (it never does
    /// unless something in it panicked).
    pub(super) fn poll(&self) -> (Vec<Event>, bool) {
        let mut events = Vec::new();
        loop {
            match self.events.try_recv() {
                Ok(event) => events.push(event),
                Err(TryRecvError::Empty) => return (events, false),
                Err(TryRecvError::Disconnected) => return (events, true),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_in_the_engine_becomes_an_error() {
        let ok = guarded("running the model", || Ok::<_, NetworkError>(7));
        assert_eq!(ok, Ok(7));
        let refused = guarded("loading the model", || {
            Err::<(), _>(NetworkError::NotOnnx {
                origin: "m.onnx".into(),
                reason: "the file is empty".into(),
            })
        });
        assert_eq!(
            refused,
            Err("not an ONNX model (the file is empty): m.onnx".to_owned())
        );
        let panicked = guarded("running the model", || -> Result<(), NetworkError> {
            panic!("shape mismatch")
        });
        let text = panicked.unwrap_err();
        assert!(text.contains("while running the model") && text.contains("shape mismatch"));
    }
}
