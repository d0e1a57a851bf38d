//! The seeded synthetic field generator: RGB + NIR sequences along a sugar-beet row (DESIGN §5).
//!
//! A field is described once in world coordinates (millimetres in a local metric frame, the row
//! along +x): soil texture is a function of the world position, and every plant has a fixed
//! position, SEP and genome from which its leaves in any week follow. A sequence is one run of a
//! camera along the row, 1296×966 frames at 0.3 mm per pixel with about 50 % overlap; each frame
//! is rendered from the run's *true* pose, while `poses.csv` records poses with GNSS-like errors.
//! Two sequences on one field (see [`SynthConfig::fields`]) are two runs days apart: the same
//! plants and SEPs, grown, seen along a different path.
//!
//! Everything follows from the seed: the same configuration gives the same bytes, whatever the
//! number of threads (each frame's randomness is derived from the seed, the sequence and the
//! frame index).

mod field;
mod hash;
mod output;
mod plan;
mod render;
mod soil;
mod stats;
mod trajectory;

use std::collections::BTreeMap;
use std::path::PathBuf;

pub use output::{GenerateSummary, frame_name, generate_dataset};
pub use render::{BORDER_MARGIN_PX, MIN_VISIBLE_FRACTION, RenderedFrame, render_frame};
pub use stats::{
    BandStatistics, FrameStatistics, frame_statistics, median_statistics, real,
    statistics_table_markdown,
};
pub use trajectory::{
    POSE_ERROR_MEDIAN_M, POSE_ERROR_P95_M, Pose, PoseErrors, YAW_ERROR_SIGMA_RAD,
    correlated_pose_errors, pose_error_variance_m2, sample_pose_error,
};

use crate::dataset::model::{Camera, Extra};

/// Ground sampling distance of the synthetic camera, mm per full-resolution pixel (DESIGN §2).
pub const GSD_MM_PER_PX: f64 = 0.3;
/// Height of the synthetic camera above the ground, metres.
pub const CAMERA_HEIGHT_M: f64 = 0.9;
/// Frame size of the camera the paper used.
pub const FRAME_WIDTH: u32 = 1296;
pub const FRAME_HEIGHT: u32 = 966;
/// `generator.name` in the `dataset.json` of a generated dataset: how a folder is recognised as
/// an earlier output that may be regenerated.
pub const GENERATOR_NAME: &str = "stemmark-synthetic";

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    pub seed: u64,
    /// Sequence ids like `A-W4` (letters, `-` or `_`, `W` and the weeks after germination, 1–20;
    /// the growth model is tuned for weeks 4–8).
    pub sequences: Vec<String>,
    /// Frames per sequence.
    pub frames: usize,
    /// 8 or 16 bits per sample.
    pub bit_depth: u8,
    /// Frame size in pixels (the paper's camera: 1296×966). Smaller frames see less of the
    /// same field at the same scale.
    pub width: u32,
    pub height: u32,
    /// Fraction of a frame's width that the next frame shares, 0 to 0.9.
    pub overlap: f64,
    /// The field of a sequence, by sequence id. A sequence not listed is on a field of its own,
    /// named by its letters; sequences on one field are runs of it (same plants, grown).
    pub fields: BTreeMap<String, String>,
    /// Weed density of a field, weeds per m² of the strip around the row (about three dicot
    /// weeds to one grass weed), by field name. A field not listed draws its own from the seed,
    /// 26 to 54 per m²: a weed-affected field.
    pub weeds_per_m2: BTreeMap<String, f64>,
    /// `name` in `dataset.json`.
    pub name: String,
    /// How the recorded poses' errors behave along a run.
    pub pose_errors: PoseErrors,
}

impl Default for SynthConfig {
    /// The demo dataset: fields A to D at weeks 4, 5, 6 and 8, and `E-W5`, a second run of field
    /// A a week after `A-W4`; 24 frames each, 8-bit.
    fn default() -> Self {
        SynthConfig {
            seed: 2017,
            sequences: ["A-W4", "B-W5", "C-W6", "D-W8", "E-W5"]
                .map(String::from)
                .to_vec(),
            frames: 24,
            bit_depth: 8,
            width: FRAME_WIDTH,
            height: FRAME_HEIGHT,
            overlap: 0.5,
            fields: BTreeMap::from([("E-W5".to_owned(), "A".to_owned())]),
            // Like the paper's test sequences: an early field with few weeds (A), a
            // weed-affected one (B), a moderate one (C) and a late one after successful weed
            // control (D).
            weeds_per_m2: BTreeMap::from([
                ("A".to_owned(), 6.0),
                ("B".to_owned(), 40.0),
                ("C".to_owned(), 15.0),
                ("D".to_owned(), 3.0),
            ]),
            name: "stemmark synthetic demo".to_owned(),
            pose_errors: PoseErrors::Independent,
        }
    }
}

/// The nadir camera of a configuration: f = h / GSD, principal point at the frame centre.
pub fn camera_for(config: &SynthConfig) -> Camera {
    let f = CAMERA_HEIGHT_M * 1e3 / GSD_MM_PER_PX;
    Camera {
        height_m: CAMERA_HEIGHT_M,
        fx_px: f,
        fy_px: f,
        cx_px: f64::from(config.width) / 2.0,
        cy_px: f64::from(config.height) / 2.0,
        extra: Extra::new(),
    }
}

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(
        "sequence id {0:?} is not like A-W4 (letters or digits, a dash or underscore, W and the \
         weeks after germination, 1 to 20)"
    )]
    BadSequenceId(String),
    #[error("sequence {0} is listed twice")]
    DuplicateSequence(String),
    #[error("sequence {0} is not in the configuration")]
    UnknownSequence(String),
    #[error("frame {frame} is out of range: sequence {sequence} has {frames} frames")]
    FrameOutOfRange {
        sequence: String,
        frame: usize,
        frames: usize,
    },
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error(
        "refusing to write into a folder that is neither empty nor an earlier synthetic \
         dataset: {}",
        .0.display()
    )]
    OutputNotEmpty(PathBuf),
    #[error("cannot {action}: {source}: {}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot encode the PNG image: {source}: {}", path.display())]
    Png {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("cannot write the CSV file: {source}: {}", path.display())]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
}
