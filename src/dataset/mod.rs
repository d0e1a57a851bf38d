//! Datasets on disk: the model, atomic saves, schema validation, loaders and the plantcentroids
//! layout (DESIGN §3).
//!
//! - [`model`]: the on-disk types; [`schema`]: their JSON Schema, checking and version dispatch.
//! - [`load`]: [`Dataset::open`] (native or plantcentroids layout), annotations, predictions.
//! - [`frame_image`]: a frame's RGB and NIR pixels.
//! - [`validate`]: every problem of a dataset, for `stemmark validate`.
//! - [`document`]: frames and predictions read, checked and written item by item.
//! - [`io`]: atomic writes.

pub mod document;
pub mod error;
pub mod frame_image;
pub mod io;
pub mod load;
pub mod model;
pub mod names;
pub mod poses;
pub mod prediction_file;
mod scan;
pub mod schema;
pub mod tree;
pub mod validate;

pub use error::{DatasetError, Violation};
pub use frame_image::{Channel, FrameImage, load_frame_image, turns_sideways};
pub use load::{
    Dataset, Frame, Layout, Sequence, check_predictions, load_predictions, save_annotation_file,
    save_annotation_taken, save_dataset_meta, save_predictions, save_sequence_meta,
};
pub use model::*;
pub use names::{canonical_sequence_id, parse_weeks, plain_name_problem, sequence_ids_match};
pub use poses::{FramePose, POSES_FILE, PoseError, PoseTable, read_poses};
pub use scan::annotations_linked_outside;
pub use validate::{Problem, ValidationReport, check_annotation, check_camera, validate_dataset};
