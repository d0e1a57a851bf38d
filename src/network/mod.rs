//! The built-in network and users' ONNX models: loading, the model contract, inference.
//!
//! A model maps a frame downsampled by its factor (R, G, B, NIR in [0, 1], `[N, 4, H, W]`) to
//! the SEP likelihood map at the same size (`[N, 1, H, W]`, DESIGN §4.2 and §6). Inference runs
//! on tract (pure Rust, ONNX read at run time): [`Network::load`] checks a file against the
//! contract ([`contract`]) and refuses one that breaks it with a message saying how;
//! [`Network::predict_frame`] pads to the model's stride, infers, crops back and extracts SEPs
//! (DESIGN §4.3) in full-resolution pixels.

pub mod contract;
mod engine;
mod error;
#[cfg(feature = "onnxruntime")]
mod onnxruntime;

pub use contract::ModelInfo;
pub use engine::{
    ENGINE_TOLERANCE, FramePrediction, MAX_INPUT_PIXELS, MAX_MODEL_BYTES, Network, ScoreCutOff,
    card_cut_off,
};

/// The environment variable naming an onnxruntime library to run models on (the `onnxruntime`
/// feature), read where no `--onnxruntime` is given; the workbench reads only this.
pub const ONNXRUNTIME_ENV: &str = "STEMMARK_ONNXRUNTIME";
pub use error::NetworkError;

/// How messages name the built-in model ([`Network::origin`] of [`Network::builtin`]).
pub const BUILTIN_ORIGIN: &str = "the built-in model";

/// The built-in model's score cut-off: the cut-off of highest F1 at the table threshold
/// (12 mm) over its 72 validation frames (seed 202, A-W4, B-W5 and C-W8, 24 frames each; README,
/// "Model card"): `stemmark eval`'s `overall.table.best_f1` there is 0.4795 (precision 0.968,
/// recall 0.910, F1 0.938), kept here a hair below so that detection stays in.
/// `stemmark landmarks --pred` takes it by default.
pub const BUILTIN_SCORE_CUT_OFF: f64 = 0.479;

/// The built-in model's ONNX file, shipped in `assets/` and compiled into the binary.
pub const BUILTIN_ONNX: &[u8] = include_bytes!("../../assets/network/stemmark-sep.onnx");

impl Network {
    /// Runs inference on the onnxruntime library that [`ONNXRUNTIME_ENV`] names, when it is set
    /// and not empty (the workbench's way to choose the engine); tract otherwise.
    pub fn use_onnxruntime_from_env(&mut self) -> Result<(), NetworkError> {
        match std::env::var_os(ONNXRUNTIME_ENV).filter(|v| !v.is_empty()) {
            Some(library) => self.use_onnxruntime(std::path::Path::new(&library)),
            None => Ok(()),
        }
    }

    /// The built-in model (DESIGN §6), trained by the project's training package on synthetic
    /// fields; see the model card in the README.
    pub fn builtin() -> Result<Self, NetworkError> {
        let mut network = Self::from_bytes(BUILTIN_ONNX, BUILTIN_ORIGIN.to_owned())?;
        network.set_score_cut_off(Some(ScoreCutOff {
            score: BUILTIN_SCORE_CUT_OFF,
            from: "the built-in model's card".to_owned(),
        }));
        Ok(network)
    }
}
