//! The model contract (DESIGN §6): what an ONNX file must be for stemmark to run it, checked on load.
//!
//! Input `[N, 4, H, W]` float32 in [0, 1] (R, G, B, NIR), output `[N, 1, H, W]` in [0, 1],
//! with dynamic H and W. The ONNX metadata carries the stride the input must be padded to, the
//! downsampling factor from the full-resolution frame, the sigma the model was trained for and
//! the channel order (`stemmark.*` keys, written by the training package).

use std::collections::HashMap;
use std::sync::Arc;

use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::{Factoid, ShapeFactoid};

/// What the metadata of a model says about it.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelInfo {
    /// Height and width of the input must be multiples of this (the network's total stride).
    pub stride: u32,
    /// Downsampling factor from the full-resolution frame to the network's input.
    pub downsample: u32,
    /// Sigma of the ground truth the model was trained on, in pixels of its input.
    pub sigma_px: Option<f64>,
    /// Channel order, e.g. `R,G,B,NIR`.
    pub channels: String,
    /// Free text from the training package: data, steps, preset.
    pub description: String,
    /// Size of the ONNX file in bytes.
    pub file_bytes: usize,
}

/// The channel order stemmark feeds (DESIGN §6).
pub const CHANNELS: &str = "R,G,B,NIR";
/// Stride assumed for a model that does not state one: padding to 32 suits any common encoder.
pub const FALLBACK_STRIDE: u32 = 32;
/// Downsampling assumed for a model that does not state one: the paper's.
pub const FALLBACK_DOWNSAMPLE: u32 = 2;

const KEY_PREFIX: &str = "onnx.metadata_props.stemmark.";

/// Reads the `stemmark.*` metadata from a parsed model's properties; keys that are absent take
/// the defaults above, keys that are present must parse. `Err` says which key is wrong.
pub fn read_info(
    properties: &HashMap<String, Arc<Tensor>>,
    file_bytes: usize,
) -> Result<ModelInfo, String> {
    let text = |key: &str| -> Option<String> {
        let tensor = properties.get(&format!("{KEY_PREFIX}{key}"))?;
        let view = tensor.as_plain_ram()?;
        view.to_scalar::<String>().ok().cloned()
    };
    let number = |key: &str, fallback: u32| -> Result<u32, String> {
        match text(key) {
            None => Ok(fallback),
            Some(v) => match v.trim().parse::<u32>() {
                Ok(n) if (1..=1024).contains(&n) => Ok(n),
                _ => Err(format!(
                    "its metadata stemmark.{key} is {v:?}, not a whole number from 1 to 1024"
                )),
            },
        }
    };
    let stride = number("stride", FALLBACK_STRIDE)?;
    let downsample = number("downsample", FALLBACK_DOWNSAMPLE)?;
    let sigma_px = match text("sigma_px") {
        None => None,
        Some(v) => match v.trim().parse::<f64>() {
            Ok(s) if s.is_finite() && s > 0.0 => Some(s),
            _ => {
                return Err(format!(
                    "its metadata stemmark.sigma_px is {v:?}, not a positive number"
                ));
            }
        },
    };
    let channels = text("channels").unwrap_or_else(|| CHANNELS.to_owned());
    let normalised: String = channels
        .split(',')
        .map(|c| c.trim().to_ascii_uppercase())
        .collect::<Vec<_>>()
        .join(",");
    if normalised != CHANNELS {
        return Err(format!(
            "its channels are {channels:?}; stemmark feeds {CHANNELS} (metadata stemmark.channels)"
        ));
    }
    Ok(ModelInfo {
        stride,
        downsample,
        sigma_px,
        channels: normalised,
        description: text("description").unwrap_or_default(),
        file_bytes,
    })
}

/// Checks the declared input and output of a parsed model against the contract: one input of
/// rank 4 with 4 channels and free height and width, and one output. `Err` says what is wrong,
/// in words for the user. The output's shape is not declared to tract (the ONNX loader leaves
/// output shapes to inference), so the engine's trial run on load checks it instead.
pub fn check_signature(model: &InferenceModel) -> Result<(), String> {
    let inputs = model.input_outlets().map_err(|e| e.to_string())?;
    if inputs.len() != 1 {
        return Err(format!(
            "it has {} inputs; stemmark needs one, [N, 4, H, W] float32 (R, G, B, NIR)",
            inputs.len()
        ));
    }
    let outputs = model.output_outlets().map_err(|e| e.to_string())?;
    if outputs.len() != 1 {
        return Err(format!(
            "it has {} outputs; stemmark needs one, the likelihood map [N, 1, H, W]",
            outputs.len()
        ));
    }
    let input = model.input_fact(0).map_err(|e| e.to_string())?;
    if let Some(dt) = input.datum_type.concretize()
        && dt != f32::datum_type()
    {
        return Err(format!("its input is {dt:?}; stemmark needs float32"));
    }
    let dims = concrete_dims(&input.shape);
    if let Some(rank) = input.shape.rank().concretize()
        && rank != 4
    {
        return Err(format!(
            "its input has {rank} dimensions ({}); stemmark needs [N, 4, H, W]",
            describe(&dims)
        ));
    }
    if let Some(Some(c)) = dims.get(1)
        && *c != 4
    {
        return Err(format!(
            "its input has {c} channels ({}); stemmark needs 4 (R, G, B, NIR)",
            describe(&dims)
        ));
    }
    if let (Some(Some(h)), Some(Some(w))) = (dims.get(2), dims.get(3)) {
        return Err(format!(
            "its input has a fixed size of {w}×{h} px ({}); stemmark needs dynamic height and \
             width (export it with dynamic axes)",
            describe(&dims)
        ));
    }
    Ok(())
}

/// Each dimension of a shape fact: `Some(n)` where known as a number, `None` where symbolic or
/// unknown. Empty when the rank is unknown.
fn concrete_dims(shape: &ShapeFactoid) -> Vec<Option<i64>> {
    shape
        .dims()
        .map(|d| d.concretize().and_then(|d| d.to_i64().ok()))
        .collect()
}

fn describe(dims: &[Option<i64>]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| d.map_or_else(|| "?".to_owned(), |n| n.to_string()))
        .collect();
    format!("[{}]", parts.join(", "))
}
