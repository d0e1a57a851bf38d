//! The on-disk types of a dataset (DESIGN §3), shared by the schema, the loaders and the writers.
//!
//! Every struct keeps the keys it does not know in `extra`, so that a file written by a newer
//! tool (or edited by hand) survives a load/save round trip. The JSON Schema files in
//! `dataset_schema/` are generated from these types.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::geometry::Point;

/// Schema version written by this build, for every file kind.
pub const SCHEMA_VERSION: u32 = 1;

/// Unknown keys of a JSON object, kept in their order.
pub type Extra = Map<String, Value>;

fn is_false(value: &bool) -> bool {
    !*value
}

/// How annotators mark a class: one click on the SEP, or a polygon around the emergence region.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GeometryKind {
    Point,
    Polygon,
}

/// One plant class of the dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ClassDef {
    /// Machine name, e.g. `sugar_beet`.
    #[schemars(length(min = 1))]
    pub name: String,
    /// Point (rosette plants) or polygon (herbaceous plants: the centroid becomes the SEP).
    pub geometry: GeometryKind,
    /// Display colour as `#rrggbb`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(regex(pattern = r"^#[0-9a-fA-F]{6}$"))]
    pub color: Option<String>,
    #[serde(flatten)]
    pub extra: Extra,
}

impl ClassDef {
    pub fn new(name: &str, geometry: GeometryKind, color: &str) -> Self {
        Self {
            name: name.to_owned(),
            geometry,
            color: Some(color.to_owned()),
            extra: Extra::new(),
        }
    }
}

/// The default classes (DESIGN §3).
pub fn default_classes() -> Vec<ClassDef> {
    vec![
        ClassDef::new("sugar_beet", GeometryKind::Point, "#2ecc40"),
        ClassDef::new("dicot_weed", GeometryKind::Point, "#ff851b"),
        ClassDef::new("grass_weed", GeometryKind::Polygon, "#f012be"),
    ]
}

/// A nadir pinhole camera over flat ground (DESIGN §4.6). Intrinsics in full-resolution pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Camera {
    /// Height of the optical centre above the ground, in metres.
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub height_m: f64,
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub fx_px: f64,
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub fy_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
    #[serde(flatten)]
    pub extra: Extra,
}

/// `dataset.json`: what holds for every sequence of the dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DatasetMeta {
    /// Format version of this file; this build writes and reads version 1.
    #[schemars(extend("const" = 1))]
    pub schema_version: u32,
    #[schemars(length(min = 1))]
    pub name: String,
    #[schemars(length(min = 1))]
    pub classes: Vec<ClassDef>,
    /// Ground sampling distance: millimetres per full-resolution pixel at the nadir.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub gsd_mm_per_px: Option<f64>,
    /// Default sigma of the ground-truth likelihood, in pixels of the network's input
    /// (the full-resolution image downsampled by `network_downsample`).
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub default_sigma_px: f64,
    /// Downsampling factor from the full-resolution frame to the network's input.
    #[schemars(range(min = 1))]
    pub network_downsample: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<Camera>,
    #[serde(flatten)]
    pub extra: Extra,
}

impl DatasetMeta {
    pub fn new(name: &str) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            name: name.to_owned(),
            classes: default_classes(),
            gsd_mm_per_px: None,
            default_sigma_px: 17.0,
            network_downsample: 2,
            camera: None,
            extra: Extra::new(),
        }
    }

    pub fn class(&self, name: &str) -> Option<&ClassDef> {
        self.classes.iter().find(|c| c.name == name)
    }
}

/// `sequence.json`: one image sequence, e.g. `A-W4`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SequenceMeta {
    /// Format version of this file; this build writes and reads version 1.
    #[schemars(extend("const" = 1))]
    pub schema_version: u32,
    /// `A-W4`: sequence letter(s), weeks after germination.
    #[schemars(length(min = 1))]
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weeks_after_germination: Option<u32>,
    /// Recording date, ISO 8601 (`2016-05-12`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("format" = "date"))]
    pub date: Option<String>,
    /// Which field (or crop row) this sequence was recorded on, so runs of one field pair up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
    #[serde(flatten)]
    pub extra: Extra,
}

/// Width and height of a full-resolution frame, in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ImageSize {
    #[schemars(range(min = 1))]
    pub width: u32,
    #[schemars(range(min = 1))]
    pub height: u32,
}

/// How far annotation of a frame has got.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    #[default]
    Unlabelled,
    InProgress,
    Done,
    Reviewed,
}

impl FrameStatus {
    /// Whether the frame's annotation is finished (done or reviewed): what `stemmark eval` and
    /// review mode evaluate unless asked for every frame.
    pub fn is_annotated(self) -> bool {
        matches!(self, Self::Done | Self::Reviewed)
    }
}

/// One annotated plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Plant {
    /// Stable id, unique within the frame.
    pub id: u64,
    /// A class name of `dataset.json`.
    #[schemars(length(min = 1))]
    pub class: String,
    /// The stem emerging point `[x, y]` in full-resolution pixels. For a polygon plant it is the
    /// polygon's area centroid, re-derived whenever the file is loaded.
    pub sep: [f64; 2],
    /// Emergence region `[[x, y], ...]` for polygon classes (DESIGN §4.1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(length(min = 3))]
    pub polygon: Option<Vec<[f64; 2]>>,
    /// The annotator was not sure: left out of the ground truth, ignored by the evaluation.
    #[serde(default, skip_serializing_if = "is_false")]
    pub uncertain: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    #[serde(flatten)]
    pub extra: Extra,
}

impl Plant {
    pub fn point(id: u64, class: &str, sep: Point) -> Self {
        Self {
            id,
            class: class.to_owned(),
            sep: sep.into(),
            polygon: None,
            uncertain: false,
            note: None,
            extra: Extra::new(),
        }
    }

    pub fn sep_point(&self) -> Point {
        Point::from(self.sep)
    }
}

/// `annotations/<frame>.json`: the plants of one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameAnnotation {
    /// Format version of this file; this build writes and reads version 1.
    #[schemars(extend("const" = 1))]
    pub schema_version: u32,
    pub image: ImageSize,
    #[serde(default)]
    pub status: FrameStatus,
    #[serde(default)]
    pub plants: Vec<Plant>,
    #[serde(flatten)]
    pub extra: Extra,
}

impl FrameAnnotation {
    pub fn new(image: ImageSize) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            image,
            status: FrameStatus::Unlabelled,
            plants: Vec::new(),
            extra: Extra::new(),
        }
    }

    /// SEPs that shape the ground truth: every plant not marked uncertain.
    pub fn certain_seps(&self) -> Vec<Point> {
        self.plants
            .iter()
            .filter(|p| !p.uncertain)
            .map(Plant::sep_point)
            .collect()
    }

    pub fn uncertain_seps(&self) -> Vec<Point> {
        self.plants
            .iter()
            .filter(|p| p.uncertain)
            .map(Plant::sep_point)
            .collect()
    }

    /// One more than the largest plant id (ids are never reused within a frame).
    pub fn next_plant_id(&self) -> u64 {
        self.plants.iter().map(|p| p.id + 1).max().unwrap_or(1)
    }
}

/// One detected SEP, in full-resolution pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ScoredSep {
    pub x: f64,
    pub y: f64,
    /// Confidence: the mean likelihood of the detection's peak region (DESIGN §4.3).
    pub score: f64,
}

impl ScoredSep {
    pub fn point(&self) -> Point {
        Point::new(self.x, self.y)
    }
}

/// A predictions file: the SEPs found in one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Predictions {
    /// Format version of this file; this build writes and reads version 1.
    #[schemars(extend("const" = 1))]
    pub schema_version: u32,
    /// Sequence id, e.g. `A-W4`.
    pub sequence: String,
    /// Frame name (the image file's stem).
    pub frame: String,
    /// Downsampling factor of the map the SEPs were extracted from; SEPs are full resolution.
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub downsample: f64,
    /// The likelihood map they came from, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    pub seps: Vec<ScoredSep>,
    #[serde(flatten)]
    pub extra: Extra,
}
