//! Running a likelihood model with tract: loading and checking it, padding, inference, cropping.

use std::cell::Cell;
use std::collections::HashMap;
use std::io::Cursor;
use std::path::Path;
use std::sync::{Arc, Mutex, Once};

use ndarray::{Array2, Axis, Ix2};
use tract_linalg::multithread::{Executor, multithread_tract_scope};
use tract_onnx::prelude::*;

use super::contract::{ModelInfo, check_signature, read_info};
use super::error::NetworkError;
use crate::dataset::FrameImage;
use crate::detection::Detection;
use crate::export::{StackedImage, downsample_stack};

/// How far outside [0, 1] an output value may be (float rounding of a sigmoid or a clamp).
const LIKELIHOOD_SLACK: f32 = 1e-4;

/// The largest ONNX file stemmark reads (the built-in one is far smaller).
pub const MAX_MODEL_BYTES: u64 = 1 << 30;
/// The largest input, in pixels of the network (after downsampling), run as one piece:
/// about 4096 × 4096, a 8192 × 8192 frame at the paper's downsampling.
pub const MAX_INPUT_PIXELS: usize = 4096 * 4096;

type Plan = Arc<TypedRunnableModel>;

/// A loaded model, checked against the contract, ready to run on frames of any size.
///
/// Plans are optimised per padded input size on first use and kept, so every frame of a
/// sequence after the first runs on a plan made for its size. Safe to share between threads;
/// runs are serialised by tract's executor, not by the caller.
pub struct Network {
    origin: String,
    info: ModelInfo,
    /// The score cut-off the model's card states, where it has one.
    score_cut_off: Option<ScoreCutOff>,
    model: InferenceModel,
    plans: Mutex<HashMap<(usize, usize), Plan>>,
    executor: Executor,
    threads: usize,
    /// The ONNX bytes, for an onnxruntime session made later.
    #[cfg(feature = "onnxruntime")]
    onnx: Vec<u8>,
    /// Set by [`Network::use_onnxruntime`]: inference runs there instead of on tract.
    #[cfg(feature = "onnxruntime")]
    onnxruntime: Option<super::onnxruntime::OnnxRuntime>,
}

/// The largest difference between onnxruntime's and tract's outputs on the trial input that
/// [`Network::use_onnxruntime`] accepts (the agreement figure).
pub const ENGINE_TOLERANCE: f32 = 1e-4;

impl std::fmt::Debug for Network {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Network")
            .field("origin", &self.origin)
            .field("info", &self.info)
            .field("threads", &self.threads)
            .finish_non_exhaustive()
    }
}

/// A score cut-off set where a model was trained, and where it was read.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoreCutOff {
    /// Detections scored at or above this are kept.
    pub score: f64,
    /// Where it comes from, for messages: `the built-in model's card`, or the card's path.
    pub from: String,
}

/// The score cut-off of the model card `card.json` beside `model`, if it is one and states
/// one in [0, 1]. A card that is missing, unreadable or of another kind is no cut-off: the
/// model itself loads all the same.
pub fn card_cut_off(model: &Path) -> Option<ScoreCutOff> {
    let card = model.parent()?.join(crate::training::CARD_FILE);
    let value: serde_json::Value = serde_json::from_slice(&std::fs::read(&card).ok()?).ok()?;
    if value.get("kind")?.as_str()? != crate::training::CARD_KIND {
        return None;
    }
    let score = value.get("score_cut_off")?.as_f64()?;
    (0.0..=1.0).contains(&score).then(|| ScoreCutOff {
        score,
        from: card.display().to_string(),
    })
}

/// One frame's prediction: the likelihood map at the network's resolution and the SEPs
/// extracted from it (DESIGN §4.3), in full-resolution pixels.
#[derive(Clone, Debug)]
pub struct FramePrediction {
    pub map: Array2<f32>,
    /// Factor from the full-resolution frame to `map`.
    pub downsample: u32,
    pub seps: Vec<Detection>,
}

impl Network {
    /// Loads an ONNX file and checks it against the contract.
    pub fn load(path: &Path) -> Result<Self, NetworkError> {
        let origin = path.display().to_string();
        let io = |source| NetworkError::Io {
            path: path.to_owned(),
            source,
        };
        let bytes = std::fs::metadata(path).map_err(io)?.len();
        if bytes > MAX_MODEL_BYTES {
            return Err(NetworkError::TooLarge { origin, bytes });
        }
        let data = std::fs::read(path).map_err(io)?;
        let mut network = Self::from_bytes(&data, origin)?;
        network.score_cut_off = card_cut_off(path);
        Ok(network)
    }

    /// Parses and checks a model from the bytes of an ONNX file; `origin` names it in messages.
    pub fn from_bytes(data: &[u8], origin: String) -> Result<Self, NetworkError> {
        if data.is_empty() {
            return Err(NetworkError::NotOnnx {
                origin,
                reason: "the file is empty".to_owned(),
            });
        }
        let onnx = tract_onnx::onnx();
        let proto = onnx
            .proto_model_for_read(&mut Cursor::new(data))
            .map_err(|e| NetworkError::NotOnnx {
                origin: origin.clone(),
                reason: root_cause(&e),
            })?;
        if proto.graph.is_none() {
            return Err(NetworkError::NotOnnx {
                origin,
                reason: "it holds no graph".to_owned(),
            });
        }
        let model = onnx
            .model_for_proto_model(&proto)
            .map_err(|e| NetworkError::Unsupported {
                origin: origin.clone(),
                reason: root_cause(&e),
            })?;
        let info =
            read_info(&model.properties, data.len()).map_err(|problem| NetworkError::Contract {
                origin: origin.clone(),
                problem,
            })?;
        check_signature(&model).map_err(|problem| NetworkError::Contract {
            origin: origin.clone(),
            problem,
        })?;
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let network = Self {
            origin,
            info,
            score_cut_off: None,
            model,
            plans: Mutex::new(HashMap::new()),
            executor: executor(threads),
            threads,
            #[cfg(feature = "onnxruntime")]
            onnx: data.to_vec(),
            #[cfg(feature = "onnxruntime")]
            onnxruntime: None,
        };
        network.trial_run()?;
        Ok(network)
    }

    /// Where the model came from: a path, or "the built-in model".
    pub fn origin(&self) -> &str {
        &self.origin
    }

    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// The score cut-off of the model's card, where it has one.
    pub fn score_cut_off(&self) -> Option<&ScoreCutOff> {
        self.score_cut_off.as_ref()
    }

    /// Sets the score cut-off (the built-in model's, from its card in the README).
    pub fn set_score_cut_off(&mut self, cut_off: Option<ScoreCutOff>) {
        self.score_cut_off = cut_off;
    }

    /// Threads tract uses for one inference (default: all cores).
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Sets the threads of one inference (on onnxruntime, its session is made again).
    pub fn set_threads(&mut self, threads: usize) -> Result<(), NetworkError> {
        self.threads = threads.max(1);
        self.executor = executor(self.threads);
        #[cfg(feature = "onnxruntime")]
        if let Some(library) = self.onnxruntime.take().map(|o| o.library().to_owned()) {
            self.use_onnxruntime(&library)?;
        }
        Ok(())
    }

    /// What runs inference: "tract", or "onnxruntime" and its library.
    pub fn engine(&self) -> String {
        #[cfg(feature = "onnxruntime")]
        if let Some(o) = &self.onnxruntime {
            return format!("onnxruntime ({})", o.library().display());
        }
        "tract".to_owned()
    }

    /// Runs inference on onnxruntime, loaded from `library` (the `onnxruntime` feature; without
    /// it, an error that says so). The session is checked against tract on the trial input and
    /// refused when the two differ by more than [`ENGINE_TOLERANCE`].
    #[cfg(feature = "onnxruntime")]
    pub fn use_onnxruntime(&mut self, library: &Path) -> Result<(), NetworkError> {
        self.onnxruntime = None;
        let session = super::onnxruntime::OnnxRuntime::new(library, &self.onnx, self.threads)?;
        let input = self.trial_input();
        let by_tract = self.infer(&input)?;
        self.onnxruntime = Some(session);
        let checked = self.infer(&input).and_then(|by_onnxruntime| {
            let difference = by_tract
                .iter()
                .zip(&by_onnxruntime)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            if difference > ENGINE_TOLERANCE {
                Err(NetworkError::EnginesDisagree {
                    origin: self.origin.clone(),
                    difference,
                    tolerance: ENGINE_TOLERANCE,
                })
            } else {
                Ok(())
            }
        });
        if checked.is_err() {
            self.onnxruntime = None;
        }
        checked
    }

    /// Without the `onnxruntime` feature: an error saying how to build with it.
    #[cfg(not(feature = "onnxruntime"))]
    pub fn use_onnxruntime(&mut self, library: &Path) -> Result<(), NetworkError> {
        Err(NetworkError::OnnxRuntimeUnavailable {
            library: library.to_owned(),
        })
    }

    /// Downsamples a frame by the model's factor and stacks R, G, B, NIR in [0, 1]: the input
    /// [`Network::infer`] takes (the same arithmetic as the export, DESIGN §4.5).
    pub fn prepare(&self, image: &FrameImage) -> Result<StackedImage, NetworkError> {
        let stacked = downsample_stack(image, self.info.downsample);
        if stacked.width == 0 || stacked.height == 0 {
            return Err(NetworkError::FrameTooSmall {
                width: image.width,
                height: image.height,
                downsample: self.info.downsample,
                origin: self.origin.clone(),
            });
        }
        Ok(stacked)
    }

    /// The likelihood map of a prepared input, at the input's size: padded to a multiple of the
    /// stride by repeating the edge pixels, inferred, cropped back.
    pub fn infer(&self, input: &StackedImage) -> Result<Array2<f32>, NetworkError> {
        let (w, h) = (input.width, input.height);
        if w == 0 || h == 0 {
            return Err(NetworkError::FrameTooSmall {
                width: w as u32,
                height: h as u32,
                downsample: 1,
                origin: self.origin.clone(),
            });
        }
        let stride = self.info.stride as usize;
        let (ph, pw) = (h.div_ceil(stride) * stride, w.div_ceil(stride) * stride);
        if ph.saturating_mul(pw) > MAX_INPUT_PIXELS {
            return Err(NetworkError::FrameTooLarge {
                width: w,
                height: h,
                max_pixels: MAX_INPUT_PIXELS,
            });
        }
        let data = padded_planar(input, ph, pw);
        #[cfg(feature = "onnxruntime")]
        if let Some(onnxruntime) = &self.onnxruntime {
            let (shape, values) =
                onnxruntime
                    .run(data, ph, pw)
                    .map_err(|reason| NetworkError::Inference {
                        origin: self.origin.clone(),
                        reason: format!("on onnxruntime: {reason}"),
                    })?;
            let view = ndarray::ArrayViewD::from_shape(shape.as_slice(), &values).map_err(|e| {
                NetworkError::BadOutput {
                    origin: self.origin.clone(),
                    problem: e.to_string(),
                }
            })?;
            return self.cropped(view, (h, w), (ph, pw));
        }
        let tensor =
            Tensor::from_shape(&[1, 4, ph, pw], &data).map_err(|e| self.inference_error(&e))?;
        // The engine panics on some models (an intermediate tensor too large to allocate, an
        // operator it mis-sizes): that is this model on this frame size, not a bug to crash on.
        let run = || -> Result<_, NetworkError> {
            let plan = self.plan(ph, pw)?;
            multithread_tract_scope(self.executor.clone(), || plan.run(tvec![tensor.into()]))
                .map_err(|e| self.inference_error(&e))
        };
        let outputs = catch_quietly(run).map_err(|panic| NetworkError::Inference {
            origin: self.origin.clone(),
            reason: format!(
                "the inference engine failed on a [1, 4, {ph}, {pw}] input ({w}×{h} px after \
                     downsampling): {}; a smaller frame, or a model with smaller intermediate \
                     tensors, may run",
                panic
            ),
        })??;
        let output = outputs.first().ok_or_else(|| NetworkError::BadOutput {
            origin: self.origin.clone(),
            problem: "it returned no output".to_owned(),
        })?;
        let kind = output.datum_type();
        if kind != f32::datum_type() {
            // tract holds int64 outputs as symbolic dimensions (TDim): say what the file says.
            let problem = if kind.is_integer() || kind == DatumType::TDim {
                "its output holds integers, not float32 likelihoods".to_owned()
            } else {
                format!("its output is of type {kind:?}, not float32 likelihoods")
            };
            return Err(NetworkError::BadOutput {
                origin: self.origin.clone(),
                problem,
            });
        }
        let view = output
            .to_plain_array_view::<f32>()
            .map_err(|e| self.inference_error(&e))?;
        self.cropped(view, (h, w), (ph, pw))
    }

    /// The top-left `h × w` of the `[1, 1, ph, pw]` output of a `[1, 4, ph, pw]` input; refuses
    /// an output of another shape or with a value that is not finite.
    fn cropped(
        &self,
        view: ndarray::ArrayViewD<'_, f32>,
        (h, w): (usize, usize),
        (ph, pw): (usize, usize),
    ) -> Result<Array2<f32>, NetworkError> {
        if view.shape() != [1, 1, ph, pw] {
            return Err(NetworkError::BadOutput {
                origin: self.origin.clone(),
                problem: format!(
                    "its output is {:?} for a [1, 4, {ph}, {pw}] input; stemmark needs \
                     [1, 1, {ph}, {pw}]",
                    view.shape()
                ),
            });
        }
        // The [0, 0] plane, its top-left h × w (the `s!` macro needs `unsafe`, which the crate
        // forbids).
        let plane = view
            .index_axis(Axis(0), 0)
            .index_axis_move(Axis(0), 0)
            .into_dimensionality::<Ix2>()
            .map_err(|e| NetworkError::BadOutput {
                origin: self.origin.clone(),
                problem: e.to_string(),
            })?;
        let cropped = plane.split_at(Axis(0), h).0.split_at(Axis(1), w).0;
        if let Some(((row, col), v)) = cropped.indexed_iter().find(|(_, v)| !v.is_finite()) {
            return Err(NetworkError::BadOutput {
                origin: self.origin.clone(),
                problem: format!("it gave {v} at pixel ({col}, {row})"),
            });
        }
        // A likelihood is in [0, 1]; a model without its sigmoid (or scaled) would give scores
        // that every cut-off and AP misreads.
        let outside = |v: f32| !(-LIKELIHOOD_SLACK..=1.0 + LIKELIHOOD_SLACK).contains(&v);
        if let Some(((row, col), v)) = cropped.indexed_iter().find(|(_, v)| outside(**v)) {
            return Err(NetworkError::BadOutput {
                origin: self.origin.clone(),
                problem: format!(
                    "it gave {v} at pixel ({col}, {row}); its output must be a likelihood in \
                     [0, 1] (does its last layer end in a sigmoid?)"
                ),
            });
        }
        Ok(cropped.to_owned())
    }

    /// SEPs of a likelihood map at this model's downsampling, in full-resolution pixels.
    pub fn extract(&self, map: &Array2<f32>) -> Result<Vec<Detection>, NetworkError> {
        crate::detection::extract_seps_full_res(map.view(), f64::from(self.info.downsample))
            .map_err(|e| NetworkError::BadOutput {
                origin: self.origin.clone(),
                problem: e.to_string(),
            })
    }

    /// [`Network::prepare`], [`Network::infer`] and [`Network::extract`] in one call.
    pub fn predict_frame(&self, image: &FrameImage) -> Result<FramePrediction, NetworkError> {
        let input = self.prepare(image)?;
        let map = self.infer(&input)?;
        let seps = self.extract(&map)?;
        Ok(FramePrediction {
            map,
            downsample: self.info.downsample,
            seps,
        })
    }

    /// The optimised plan for a padded input size, made on first use.
    fn plan(&self, ph: usize, pw: usize) -> Result<Plan, NetworkError> {
        let mut plans = self
            .plans
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(plan) = plans.get(&(ph, pw)) {
            return Ok(plan.clone());
        }
        let plan = self
            .model
            .clone()
            .with_input_fact(0, f32::fact([1, 4, ph, pw]).into())
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| NetworkError::Unsupported {
                origin: self.origin.clone(),
                reason: format!("for a [1, 4, {ph}, {pw}] input: {}", root_cause(&e)),
            })?;
        // A plan per size: a dataset has one or two sizes, a user clicking through odd crops a
        // few more. Keep the cache bounded all the same.
        if plans.len() >= 8 {
            plans.clear();
        }
        plans.insert((ph, pw), plan.clone());
        Ok(plan)
    }

    /// Runs the model once on a small input, so that a model which cannot run, or gives an
    /// output of another size, is refused on load rather than on the first frame.
    fn trial_run(&self) -> Result<(), NetworkError> {
        self.infer(&self.trial_input()).map(|_| ())
    }

    /// A small square input with some structure (a uniform one would hide most of a model's
    /// weights from a comparison of engines): two strides, at least 32 px, on a side.
    fn trial_input(&self) -> StackedImage {
        let side = (2 * self.info.stride as usize).max(32);
        let (width, height) = (side, side);
        let pixels = (0..width * height)
            .map(|i| {
                let (x, y) = ((i % width) as f32, (i / width) as f32);
                let wave = |f: f32| 0.5 + 0.4 * (f * x + 0.7 * f * y).sin();
                [wave(0.21), wave(0.13), wave(0.37), wave(0.05)]
            })
            .collect();
        StackedImage {
            width,
            height,
            pixels,
        }
    }

    fn inference_error(&self, e: &TractError) -> NetworkError {
        NetworkError::Inference {
            origin: self.origin.clone(),
            reason: root_cause(e),
        }
    }
}

fn executor(threads: usize) -> Executor {
    if threads <= 1 {
        Executor::SingleThread
    } else {
        Executor::multithread(threads)
    }
}

/// The input as the data of a `[1, 4, ph, pw]` tensor, channel-planar, the right and bottom borders filled
/// by repeating the last column and row (zeros would read as a dark edge).
fn padded_planar(input: &StackedImage, ph: usize, pw: usize) -> Vec<f32> {
    let (w, h) = (input.width, input.height);
    let plane = ph * pw;
    let mut data = vec![0f32; 4 * plane];
    for row in 0..ph {
        let src_row = row.min(h - 1);
        let Some(src) = input.pixels.get(src_row * w..(src_row + 1) * w) else {
            continue;
        };
        for col in 0..pw {
            let px = src.get(col.min(w - 1)).copied().unwrap_or([0.0; 4]);
            for (c, v) in px.iter().enumerate() {
                if let Some(slot) = data.get_mut(c * plane + row * pw + col) {
                    *slot = *v;
                }
            }
        }
    }
    data
}

/// The innermost message of a tract error chain, with its context above it, on one line.
fn root_cause(e: &TractError) -> String {
    let parts: Vec<String> = e.chain().map(ToString::to_string).collect();
    parts.join(": ")
}

thread_local! {
    /// Whether this thread is inside [`catch_quietly`].
    static CATCHING: Cell<bool> = const { Cell::new(false) };
}

/// Runs `run`, a panic becoming its message. While it runs, the panic hook prints nothing for
/// this thread (the message and backtrace of a failure that is the model's, not a bug, would
/// stand before the error that explains it); the panic is logged at debug level instead.
fn catch_quietly<T>(run: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if CATCHING.with(Cell::get) {
                tracing::debug!("the inference engine panicked (caught): {info}");
            } else {
                default(info);
            }
        }));
    });
    let before = CATCHING.with(|c| c.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run));
    CATCHING.with(|c| c.set(before));
    result.map_err(|payload| panic_text(payload.as_ref()))
}

/// The message a panic carried.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no reason given".to_owned())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn the_cut_off_comes_from_a_model_card_beside_the_model() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("model.onnx");
        assert_eq!(card_cut_off(&model), None, "no card");
        let card = dir.path().join(crate::training::CARD_FILE);
        let write = |value: serde_json::Value| std::fs::write(&card, value.to_string()).unwrap();
        write(serde_json::json!({"kind": crate::training::CARD_KIND, "score_cut_off": 0.42}));
        assert_eq!(
            card_cut_off(&model),
            Some(ScoreCutOff {
                score: 0.42,
                from: card.display().to_string()
            })
        );
        // Another kind of file, no cut-off, or one out of [0, 1]: none.
        write(serde_json::json!({"kind": "something else", "score_cut_off": 0.42}));
        assert_eq!(card_cut_off(&model), None);
        write(serde_json::json!({"kind": crate::training::CARD_KIND}));
        assert_eq!(card_cut_off(&model), None);
        write(serde_json::json!({"kind": crate::training::CARD_KIND, "score_cut_off": 3.0}));
        assert_eq!(card_cut_off(&model), None);
        std::fs::write(&card, b"{ not json").unwrap();
        assert_eq!(card_cut_off(&model), None);
    }
}
