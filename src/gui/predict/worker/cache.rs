//! The model thread's use of the prediction cache ([`crate::predictions::cache`]): the model's
//! key comes from the very bytes it was loaded from; a frame with a fresh entry is read, not
//! inferred; a frame inferred is stored with the stamp of its files taken before they were read.
//! A sequence run's helper thread reads the cached frames and decodes the others ahead of the
//! network, so neither the UI nor the network waits on the cache's disk work.

use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::SyncSender;

use crate::dataset::{Frame, FrameImage, load_frame_image};
use crate::network::{BUILTIN_ONNX, FramePrediction, MAX_MODEL_BYTES, Network, NetworkError};
use crate::predictions::cache::{Cached, InputStamp, ModelKey, PredictionCache};

use super::{Event, FrameOutcome, ModelSource, Prediction, Worker};
use crate::gui::loader::LoadResult;

/// What a run's helper thread has ready for the next frame.
pub(in crate::gui::predict) enum Ahead {
    Cached(Cached),
    /// Decoded, with the stamp its files had before (`None`: they could not be read).
    Decoded {
        stamp: Option<InputStamp>,
        image: LoadResult,
    },
}

/// Loads a model and its cache key from the same bytes, so that a file changed meanwhile can
/// never lend its key to the model loaded before (the checks and messages of
/// [`Network::load`]). On onnxruntime where `STEMMARK_ONNXRUNTIME` names a library: its outputs
/// agree with tract's within [`crate::network::ENGINE_TOLERANCE`], so the key stays the model's.
pub(super) fn load_keyed(source: &ModelSource) -> Result<(Network, ModelKey), NetworkError> {
    match source {
        ModelSource::Builtin => {
            let mut network = Network::builtin()?;
            network.use_onnxruntime_from_env()?;
            let key = ModelKey::of(BUILTIN_ONNX, network.info().downsample);
            Ok((network, key))
        }
        ModelSource::File(path) => {
            let io = |source| NetworkError::Io {
                path: path.clone(),
                source,
            };
            let bytes = std::fs::metadata(path).map_err(io)?.len();
            if bytes > MAX_MODEL_BYTES {
                return Err(NetworkError::TooLarge {
                    origin: path.display().to_string(),
                    bytes,
                });
            }
            let data = std::fs::read(path).map_err(io)?;
            let mut network = Network::from_bytes(&data, path.display().to_string())?;
            network.set_score_cut_off(crate::network::card_cut_off(path));
            network.use_onnxruntime_from_env()?;
            let key = ModelKey::of(&data, network.info().downsample);
            Ok((network, key))
        }
    }
}

/// Decodes a frame, stamping its files first.
fn decode(frame: &Frame) -> Ahead {
    let stamp = InputStamp::of(frame).ok();
    let image = load_frame_image(frame)
        .map(Arc::new)
        .map_err(|e| e.to_string());
    Ahead::Decoded { stamp, image }
}

/// The helper thread of a run: the frames of `sequence` in order, each read from the cache or
/// decoded; it stops when the run is dropped.
pub(super) fn read_ahead(
    sequence: &str,
    frames: &[Frame],
    cache: Option<&PredictionCache>,
    tx: &SyncSender<Ahead>,
) {
    for frame in frames {
        let ahead = match cache.map(|c| c.lookup(sequence, frame)) {
            Some(Ok(cached)) => Ahead::Cached(cached),
            Some(Err(miss)) => {
                tracing::debug!(sequence, frame = %frame.name, ?miss, "not in the cache");
                decode(frame)
            }
            None => decode(frame),
        };
        if tx.send(ahead).is_err() {
            return;
        }
    }
}

impl Worker {
    /// The cache of the model in use in the dataset at `root` (`None`: not cached).
    pub(super) fn cache(&self, root: Option<&Path>) -> Option<PredictionCache> {
        let network = self.network.as_ref()?;
        let key = self.key.clone()?;
        Some(PredictionCache::new(root?, key, network.origin()))
    }

    /// A frame asked for by itself: read from the cache of the dataset at `root` when fresh,
    /// else inferred (and stored). With a cache, the loader's `image` is not used: it may have
    /// been decoded before the files' stamp, which would make a stale entry look fresh.
    /// Returns the outcome and whether it came from the cache.
    pub(super) fn predict_frame(
        &mut self,
        sequence: &str,
        frame: &Frame,
        root: Option<&Path>,
        image: Option<Arc<FrameImage>>,
    ) -> (FrameOutcome, bool) {
        if self.network().is_none() {
            return (FrameOutcome::NoModel, false);
        }
        let Some(cache) = self.cache(root) else {
            // The UI hands over the loader's image only once it has checked it against the
            // files' stamp.
            let stamp = InputStamp::of(frame).ok();
            let result = self.infer(frame, image.map(Ok));
            return (self.outcome(result, stamp), false);
        };
        match cache.lookup(sequence, frame) {
            Ok(cached) => (self.cached_outcome(cached), true),
            Err(miss) => {
                tracing::debug!(sequence, frame = %frame.name, ?miss, "not in the cache");
                self.predict_ahead(sequence, frame, Some(&cache), decode(frame))
            }
        }
    }

    /// A frame as a run's helper thread prepared it: the cached prediction, or the decoded image
    /// inferred and stored in `cache`.
    pub(super) fn predict_ahead(
        &mut self,
        sequence: &str,
        frame: &Frame,
        cache: Option<&PredictionCache>,
        ahead: Ahead,
    ) -> (FrameOutcome, bool) {
        match ahead {
            Ahead::Cached(cached) => (self.cached_outcome(cached), true),
            Ahead::Decoded { stamp, image } => {
                let result = self.infer(frame, Some(image));
                if let (Ok((prediction, ms)), Some(cache), Some(stamp)) = (&result, cache, &stamp)
                    && let Err(e) = cache.store(sequence, frame, stamp, prediction, *ms)
                {
                    self.cache_not_written(&e.to_string());
                }
                (self.outcome(result, stamp), false)
            }
        }
    }

    fn outcome(
        &self,
        result: Result<(FramePrediction, f64), FrameOutcome>,
        input: Option<InputStamp>,
    ) -> FrameOutcome {
        match (result, &self.network) {
            (Ok((prediction, ms)), Some(network)) => FrameOutcome::Predicted(Box::new(
                Prediction::new(network.origin(), prediction, ms, input),
            )),
            (Ok(_), None) => FrameOutcome::NoModel,
            (Err(outcome), _) => outcome,
        }
    }

    fn cached_outcome(&self, cached: Cached) -> FrameOutcome {
        self.outcome(
            Ok((cached.prediction, cached.inference_ms)),
            Some(cached.input),
        )
    }

    /// Says once per model thread that the cache cannot be written; the log has every case.
    fn cache_not_written(&mut self, error: &str) {
        tracing::warn!("prediction not cached: {error}");
        if !self.cache_warned {
            self.cache_warned = true;
            self.send(Event::CacheNotWritten(error.to_owned()));
        }
    }
}
