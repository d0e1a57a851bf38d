//! Opening a dataset in either layout; loading and saving annotations and predictions.
//!
//! Native layout (DESIGN §3):
//! ```text
//! <dataset>/dataset.json
//! <dataset>/sequences/<seq>/sequence.json
//! <dataset>/sequences/<seq>/rgb/<frame>.png
//! <dataset>/sequences/<seq>/nir/<frame>.png
//! <dataset>/sequences/<seq>/annotations/<frame>.json
//! ```
//! plantcentroids layout (read-only): `<root>/A_W4/{rgb_undistorted,nir,label_sparse}/<frame>.png`,
//! or `<root>` being one such sequence folder.

use std::path::Path;

use crate::dataset::document;
use crate::dataset::error::size_of;
use crate::dataset::error::{DatasetError, Violations};
use crate::dataset::frame_image::{nonzero_pixel_centres, read_png, read_png_size};
use crate::dataset::io::{write_file, write_json};
use crate::dataset::model::{
    DatasetMeta, FrameAnnotation, FrameStatus, ImageSize, Plant, SequenceMeta,
};
pub use crate::dataset::prediction_file::{check_predictions, load_predictions, save_predictions};
use crate::dataset::scan::{self, Issue};
use crate::dataset::schema::{self, FileKind};
pub use crate::dataset::tree::{
    Dataset, Frame, Layout, Sequence, folder_name, plantcentroids_meta,
    plantcentroids_sequence_meta,
};
use crate::dataset::validate::check_annotation;
use crate::geometry::Point;

/// The class every plantcentroids SEP gets.
pub const PLANTCENTROIDS_CLASS: &str = "sugar_beet";

impl Dataset {
    /// Opens the dataset at `path`: a folder with `dataset.json` (or that file itself), a
    /// plantcentroids folder of sequence folders, or one plantcentroids sequence folder.
    ///
    /// Reads and checks `dataset.json` and every `sequence.json` and lists the frames (RGB
    /// images); images and annotations are read later, one frame at a time. A file name that is
    /// not UTF-8, or any JSON file that does not load, is an error naming it.
    pub fn open(path: &Path) -> Result<Dataset, DatasetError> {
        let scanned = scan::scan(path)?;
        if let Some(error) = scanned.issues.into_iter().find_map(Issue::into_fatal) {
            return Err(error);
        }
        Ok(scanned.dataset)
    }

    /// Loads a frame's annotation.
    ///
    /// Native: the file is checked against the schema of its version, deserialized, each polygon
    /// plant's `sep` is re-derived as its polygon's area centroid (DESIGN §4.1), and the frame is
    /// checked (see [`check_annotation`]: image size equal to the RGB image's, plant ids unique,
    /// SEPs inside the image, classes known with the right geometry); any problem is an error
    /// naming the file, the JSON pointer and, for plants, the plant id. A missing file is an
    /// unlabelled frame of the RGB image's size.
    ///
    /// Plantcentroids: every non-zero pixel (row i, col j) of the `label_sparse` image is one
    /// `sugar_beet` SEP at (j + 0.5, i + 0.5), ids 1, 2, ... in row-major order, status done; the
    /// label image must have the RGB image's size. A missing label image is an unlabelled frame.
    pub fn load_annotation(
        &self,
        _seq: &Sequence,
        frame: &Frame,
    ) -> Result<FrameAnnotation, DatasetError> {
        match self.layout {
            Layout::Native => load_native_annotation(&self.meta, frame),
            Layout::PlantCentroids => load_label_annotation(frame),
        }
    }

    /// Saves a frame's annotation atomically (a failed save leaves the old file as it was).
    ///
    /// The annotation is checked first, exactly as [`Dataset::load_annotation`] checks a file
    /// (schema and frame checks), polygon SEPs re-derived; an invalid annotation is refused and
    /// nothing is written. Plantcentroids datasets are read-only: saving is refused.
    pub fn save_annotation(
        &self,
        _seq: &Sequence,
        frame: &Frame,
        ann: &FrameAnnotation,
    ) -> Result<(), DatasetError> {
        if self.is_read_only() {
            return Err(DatasetError::ReadOnly {
                path: frame.annotation.clone(),
            });
        }
        let image = read_png_size(&frame.rgb, "RGB image")?;
        save_annotation_file(&frame.annotation, ann, Some(&self.meta), Some(image))
    }
}

/// Saves an annotation file atomically at `path` (creating its folder), for writers that have no
/// opened [`Dataset`] (the synthetic generator, importers). The annotation is checked first with
/// [`check_annotation`] (against `meta`'s classes and the image size, where given) and the
/// schema, polygon SEPs re-derived; an invalid annotation is refused and nothing is written.
pub fn save_annotation_file(
    path: &Path,
    ann: &FrameAnnotation,
    meta: Option<&DatasetMeta>,
    image_size: Option<ImageSize>,
) -> Result<(), DatasetError> {
    save_annotation_taken(path, ann.clone(), meta, image_size)
}

/// [`save_annotation_file`] of an annotation the caller gives up (no copy of its plants).
pub fn save_annotation_taken(
    path: &Path,
    mut ann: FrameAnnotation,
    meta: Option<&DatasetMeta>,
    image_size: Option<ImageSize>,
) -> Result<(), DatasetError> {
    let violations = check_annotation(&mut ann, meta, image_size);
    if !violations.is_empty() {
        return Err(DatasetError::Invalid {
            path: path.to_owned(),
            violations: Violations(violations),
        });
    }
    let bytes = document::checked_bytes(path, &ann)?;
    write_file(path, &bytes)
}

fn load_native_annotation(
    meta: &DatasetMeta,
    frame: &Frame,
) -> Result<FrameAnnotation, DatasetError> {
    let image = read_png_size(&frame.rgb, "RGB image")?;
    if !frame.annotation.exists() {
        return Ok(FrameAnnotation::new(image));
    }
    let path = &frame.annotation;
    let mut ann: FrameAnnotation = document::parse_file(path)?;
    let violations = check_annotation(&mut ann, Some(meta), Some(image));
    if violations.is_empty() {
        Ok(ann)
    } else {
        Err(DatasetError::Invalid {
            path: path.clone(),
            violations: Violations(violations),
        })
    }
}

fn load_label_annotation(frame: &Frame) -> Result<FrameAnnotation, DatasetError> {
    let image = read_png_size(&frame.rgb, "RGB image")?;
    if !frame.annotation.exists() {
        return Ok(FrameAnnotation::new(image));
    }
    let label = read_png(&frame.annotation, "label image")?;
    let label_size = ImageSize {
        width: label.width(),
        height: label.height(),
    };
    if label_size != image {
        return Err(DatasetError::LabelSizeMismatch {
            label: frame.annotation.clone(),
            label_size: size_of(label_size),
            rgb: frame.rgb.clone(),
            rgb_size: size_of(image),
        });
    }
    let mut ann = FrameAnnotation::new(image);
    ann.status = FrameStatus::Done;
    ann.plants = nonzero_pixel_centres(&label, &frame.annotation)?
        .into_iter()
        .zip(1..)
        .map(|(sep, id)| Plant::point(id, PLANTCENTROIDS_CLASS, Point::from(sep)))
        .collect();
    Ok(ann)
}

/// Writes `<root>/dataset.json` atomically, after checking it against the schema (an invalid
/// description is refused and nothing is written). Creates `root` if needed.
pub fn save_dataset_meta(root: &Path, meta: &DatasetMeta) -> Result<(), DatasetError> {
    let path = root.join("dataset.json");
    let value = schema::to_checked_value(FileKind::Dataset, &path, meta)?;
    write_json(&path, &value)
}

/// Writes `<dir>/sequence.json` atomically, after checking it against the schema. Creates `dir`
/// if needed.
pub fn save_sequence_meta(dir: &Path, meta: &SequenceMeta) -> Result<(), DatasetError> {
    let path = dir.join("sequence.json");
    let value = schema::to_checked_value(FileKind::Sequence, &path, meta)?;
    write_json(&path, &value)
}
