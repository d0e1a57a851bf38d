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
pub use engine::{ENGINE_TOLERANCE, FramePrediction, MAX_INPUT_PIXELS, MAX_MODEL_BYTES, Network};

/// The environment variable naming an onnxruntime library to run models on (the `onnxruntime`
/// feature), read where no `--onnxruntime` is given; the workbench reads only this.
pub const ONNXRUNTIME_ENV: &str = "STEMMARK_ONNXRUNTIME";
pub use error::NetworkError;

/// How messages name the built-in model ([`Network::origin`] of [`Network::builtin`]).
pub const BUILTIN_ORIGIN: &str = "the built-in model";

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
        Self::from_bytes(BUILTIN_ONNX, BUILTIN_ORIGIN.to_owned())
    }
}
