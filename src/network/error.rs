//! Errors of loading and running a model; each says what is wrong and names the model.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    #[error("cannot read the model: {source}: {}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the model is {bytes} bytes, more than stemmark reads (1 GiB): {origin}")]
    TooLarge { origin: String, bytes: u64 },
    #[error("not an ONNX model ({reason}): {origin}")]
    NotOnnx { origin: String, reason: String },
    #[error("the ONNX model cannot be run ({reason}): {origin}")]
    Unsupported { origin: String, reason: String },
    #[error("the model does not fit stemmark's contract: {problem}: {origin}")]
    Contract { origin: String, problem: String },
    #[error(
        "the frame is {width}×{height} px, too small for the network: it needs at least one \
         pixel after downsampling by {downsample} (the model's stemmark.downsample): {origin}"
    )]
    FrameTooSmall {
        width: u32,
        height: u32,
        downsample: u32,
        origin: String,
    },
    #[error(
        "the network's input would be {width}×{height} px, more than the {max_pixels} pixels \
         stemmark runs at once"
    )]
    FrameTooLarge {
        width: usize,
        height: usize,
        max_pixels: usize,
    },
    #[error("the model failed to run ({reason}): {origin}")]
    Inference { origin: String, reason: String },
    #[error("the model's output is not a likelihood map: {problem}: {origin}")]
    BadOutput { origin: String, problem: String },
    #[error("cannot run the model on onnxruntime ({reason}): {}", library.display())]
    OnnxRuntime { library: PathBuf, reason: String },
    #[error(
        "this stemmark was built without onnxruntime support, so {} cannot be used: build it \
         with `cargo build --release --features onnxruntime`",
        library.display()
    )]
    OnnxRuntimeUnavailable { library: PathBuf },
    #[error(
        "onnxruntime and tract disagree on this model by {difference:e} (more than {tolerance:e}) \
         on a trial input: {origin}"
    )]
    EnginesDisagree {
        origin: String,
        difference: f32,
        tolerance: f32,
    },
}
