//! `card.json`: what a trained model is, what taught it and how it scored (DESIGN §6.1).

use serde::{Deserialize, Serialize};

/// One validation sequence's score at a checkpoint, at the table threshold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceScore {
    pub sequence: String,
    pub ap: f64,
    pub mad_mm: Option<f64>,
    pub mad_px: Option<f64>,
    #[serde(default)]
    pub tp: u64,
    #[serde(default)]
    pub fp: u64,
    #[serde(default, rename = "fn")]
    pub fn_count: u64,
}

/// The validation at one checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointScore {
    pub step: u32,
    pub mean_ap: f64,
    /// The table threshold, e.g. `12 mm`.
    pub threshold: String,
    pub sequences: Vec<SequenceScore>,
    /// The cut-off of highest F1 over the validation frames at the threshold (the eval
    /// report's `overall.table.best_f1`), where the package reported one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score_cut_off: Option<f64>,
}

impl CheckpointScore {
    /// From a `"kind": "val"` line of the training package's log.
    pub fn from_log(value: &serde_json::Value) -> Option<Self> {
        if value.get("kind")?.as_str()? != "val" {
            return None;
        }
        Some(Self {
            step: u32::try_from(value.get("step")?.as_u64()?).ok()?,
            mean_ap: value.get("mean_ap")?.as_f64()?,
            threshold: value
                .get("threshold")
                .and_then(|t| t.as_str())
                .unwrap_or_default()
                .to_owned(),
            sequences: serde_json::from_value(value.get("sequences")?.clone()).ok()?,
            score_cut_off: value
                .get("score_cut_off")
                .and_then(serde_json::Value::as_f64)
                .filter(|s| (0.0..=1.0).contains(s)),
        })
    }

    /// Mean MAD in mm over the sequences that have one.
    pub fn mean_mad_mm(&self) -> Option<f64> {
        let mads: Vec<f64> = self.sequences.iter().filter_map(|s| s.mad_mm).collect();
        (!mads.is_empty()).then(|| mads.iter().sum::<f64>() / mads.len() as f64)
    }
}

/// Frames of one side of the training, per sequence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameCounts {
    pub frames: usize,
    pub sequences: std::collections::BTreeMap<String, usize>,
}

/// `card.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    pub kind: String,
    pub schema_version: u32,
    pub name: String,
    pub created: String,
    pub dataset: String,
    pub dataset_root: String,
    pub train: FrameCounts,
    pub validation: FrameCounts,
    /// `sequences` (other sequences) or `held-out frames` (a seeded share of the training
    /// sequences' frames, whole).
    pub validation_kind: String,
    /// The held-out frames, `sequence/frame`, when validation holds frames out.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub held_out_frames: Vec<String>,
    pub start: String,
    pub steps: u32,
    pub batch: u32,
    pub crop: u32,
    pub lr: f64,
    pub seed: u64,
    pub sigma_px: f64,
    pub downsample: u32,
    pub checkpoints: Vec<CheckpointScore>,
    /// The checkpoint kept as `model.onnx`: the best mean validation AP.
    pub chosen_step: Option<u32>,
    pub validation_ap: Option<f64>,
    /// The chosen checkpoint's cut-off of highest F1 on the validation frames: the model's
    /// default minimum score where one cut-off is needed (`stemmark landmarks --pred`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score_cut_off: Option<f64>,
    pub seconds: f64,
    pub device: String,
    pub cpu: Option<String>,
    pub gpu: Option<String>,
    pub torch: String,
    pub python: String,
}

pub const CARD_KIND: &str = "stemmark-model-card";
pub const CARD_FILE: &str = "card.json";
