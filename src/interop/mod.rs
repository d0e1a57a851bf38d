//! Import and export of annotations in the formats other tools speak: LabelMe, COCO, CVAT 1.1.
//!
//! Pixel conventions: all three formats, like ours (DESIGN §2), put the origin at the top-left
//! corner of the top-left pixel for shapes, so points and polygon vertices are written as they
//! are — except COCO keypoints, which are pixel indices (the centre of the top-left pixel is
//! (0, 0), the convention COCO's keypoint tools and detectron2 use): a keypoint is our SEP minus
//! (0.5, 0.5). Numbers are written with Rust's shortest round-trip formatting, so a round trip
//! keeps every coordinate to the last bit (COCO keypoints: within 1e-12 px).
//!
//! What maps to what:
//! - LabelMe (one JSON per image): `point` shapes for point classes, `polygon` shapes for polygon
//!   classes; `label` = class, `group_id` = plant id, `flags.uncertain`, the note in
//!   `description`; the frame status in the image flags (`in_progress`, `done`, `reviewed`).
//! - COCO (one JSON per sequence): one category per class with the single keypoint `sep`;
//!   `keypoints: [x, y, 2]`; polygon plants also carry `segmentation` (and `area`, `bbox`);
//!   `attributes: {uncertain, plant_id, note}`; the status as `stemmark_status` of the image.
//! - CVAT for images 1.1 (one XML per sequence): `<points>` and `<polygon>`, the `uncertain`
//!   checkbox attribute (and `note`, `plant_id` text attributes) declared in `<meta>`.
//!
//! Files written by other tools have no status: their frames are imported as done.
//! Importing refuses unknown classes, shapes we do not support (naming the file and the shape),
//! and frames that already have annotations unless told to overwrite; it checks every file
//! before it writes any, so a refused import writes nothing.

pub mod coco;
pub mod cvat;
mod error;
mod import;
pub mod labelme;
mod read;
mod write;

use std::path::PathBuf;

use crate::dataset::document::Split;

use crate::dataset::{DatasetMeta, FrameAnnotation, FrameStatus, Plant};

pub use error::InteropError;
pub(crate) use error::parse_error;
pub use import::{
    ImportReport, ImportSummary, Prepared, PreparedFrame, import_into, import_with, prepare_import,
    prepare_import_with,
};
pub use read::{
    ImportOptions, MAX_INPUT_BYTES, MAX_VERTICES, PlantIds, ReadContext, ReadResult, ShapeNote,
    read_annotations, read_annotations_with,
};
pub use write::{collect, collect_with, export_dataset, write_sequences};

/// The formats we speak. What a new format must say is here, in one table ([`Self::ALL`] and
/// the methods below); the readers and writers match on it exhaustively.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum InteropFormat {
    Labelme,
    Coco,
    Cvat,
}

impl InteropFormat {
    /// Every format, in the order the dialog offers them.
    pub const ALL: [Self; 3] = [Self::Labelme, Self::Coco, Self::Cvat];

    /// The format's name in the workbench's dialog.
    pub fn label(self) -> &'static str {
        match self {
            Self::Labelme => "LabelMe JSON",
            Self::Coco => "COCO JSON",
            Self::Cvat => "CVAT for images 1.1 XML",
        }
    }

    /// What a file of the format is called in the messages about one.
    pub fn file_kind(self) -> &'static str {
        match self {
            Self::Labelme => labelme::FORMAT,
            Self::Coco => coco::FORMAT,
            Self::Cvat => cvat::FORMAT,
        }
    }

    /// The extension of the format's files, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Labelme | Self::Coco => "json",
            Self::Cvat => "xml",
        }
    }

    /// One file per frame (LabelMe), in a folder per sequence; else one file per sequence.
    pub fn file_per_frame(self) -> bool {
        match self {
            Self::Labelme => true,
            Self::Coco | Self::Cvat => false,
        }
    }

    /// What an import of the format reads: the dialog's hint for its From field.
    pub fn import_hint(self) -> &'static str {
        match self {
            Self::Labelme => "a .json file or a folder of them (one per sequence)",
            Self::Coco => "a COCO .json file (one per sequence) or a folder of them",
            Self::Cvat => "a CVAT .xml file (one per sequence) or a folder of them",
        }
    }
}

/// One frame's annotation and the image file name the other tool knows it by.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameEntry {
    /// Frame name (the RGB image's stem).
    pub frame: String,
    /// The image's file name, e.g. `0001.png`.
    pub image_file: String,
    pub annotation: FrameAnnotation,
    /// The file the frame was read from, named in import errors (for an export, the frame's
    /// annotation file).
    pub source: PathBuf,
    /// Where each plant came from in the imported file, in the order of the plants (empty for
    /// an export).
    pub origins: Vec<ShapeOrigin>,
    /// The frame's RGB image on disk (exports: LabelMe's `imagePath` is relative to it).
    pub image_path: Option<PathBuf>,
    /// Shapes of this frame left out while reading (a non-strict import): a frame whose every
    /// shape was left out gets nothing from the import.
    pub left_out: usize,
}

/// The shape of an imported file a plant came from.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ShapeOrigin {
    /// The shape's index in its file (LabelMe `shapes`, COCO `annotations`, CVAT shapes in
    /// document order).
    pub index: usize,
    pub label: String,
}

/// The frames of one sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceAnnotations {
    pub sequence: String,
    pub frames: Vec<FrameEntry>,
}

/// The top level of an imported JSON document, with the array at `key` as raw items (see
/// [`crate::dataset::document::split_object`]); a text that is not a JSON object gives its parse
/// error, or no keys where it is other JSON (the reader then names what is missing).
pub(crate) fn split_document<'a>(
    text: &'a str,
    key: &str,
    format: &'static str,
    path: &std::path::Path,
) -> Result<Split<'a>, InteropError> {
    if let Some(split) = crate::dataset::document::split_object(text, key) {
        return Ok(split);
    }
    serde_json::from_str::<serde_json::Value>(text).map_err(|e| parse_error(format, path, e))?;
    Ok((serde_json::Map::new(), None))
}

/// A plant of a polygon class: `ring` and its area centroid as the SEP. An invalid ring gets
/// (0, 0); `check_annotation`, which every import runs, refuses it and names the problem.
pub(crate) fn polygon_plant(id: u64, class: &str, ring: Vec<[f64; 2]>) -> Plant {
    let sep = crate::geometry::polygon_sep_of(&ring)
        .map(|s| s.centroid)
        .unwrap_or_default();
    let mut plant = Plant::point(id, class, sep);
    plant.polygon = Some(ring);
    plant
}

/// The class names of `meta`, for messages.
pub(crate) fn known_classes(meta: &DatasetMeta) -> String {
    meta.classes
        .iter()
        .map(|c| c.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Status from flags or a name; files of other tools have none: done.
pub(crate) fn status_from_name(name: Option<&str>) -> FrameStatus {
    match name {
        Some("unlabelled") => FrameStatus::Unlabelled,
        Some("in_progress") => FrameStatus::InProgress,
        Some("reviewed") => FrameStatus::Reviewed,
        _ => FrameStatus::Done,
    }
}

pub(crate) fn status_name(status: FrameStatus) -> &'static str {
    match status {
        FrameStatus::Unlabelled => "unlabelled",
        FrameStatus::InProgress => "in_progress",
        FrameStatus::Done => "done",
        FrameStatus::Reviewed => "reviewed",
    }
}
