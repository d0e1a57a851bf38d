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

use std::path::{Path, PathBuf};

use crate::dataset::error::{DatasetError, Violation, Violations};
use crate::dataset::frame_image::{nonzero_pixel_centres, read_png, read_png_size};
use crate::dataset::io::write_json_atomic;
use crate::dataset::model::{
    DatasetMeta, FrameAnnotation, FrameStatus, ImageSize, Plant, Predictions, SequenceMeta,
};
use crate::dataset::names::{canonical_sequence_id, parse_weeks, sequence_ids_match};
use crate::dataset::scan::{self, Issue};
use crate::dataset::schema::{self, FileKind};
use crate::dataset::validate::check_annotation;
use crate::geometry::Point;

/// The class every plantcentroids SEP gets.
pub const PLANTCENTROIDS_CLASS: &str = "sugar_beet";

/// How a dataset is laid out on disk.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layout {
    /// Ours: `dataset.json`, `sequences/<seq>/{sequence.json,rgb,nir,annotations}`.
    Native,
    /// The public plantcentroids layout: `<seq>/{rgb_undistorted,nir,label_sparse}`; read-only.
    PlantCentroids,
}

/// An opened dataset: its description and where each frame's files are. Nothing is decoded yet.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub root: PathBuf,
    pub layout: Layout,
    pub meta: DatasetMeta,
    /// Sorted by folder name (natural order).
    pub sequences: Vec<Sequence>,
}

/// One image sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    pub meta: SequenceMeta,
    /// The sequence's folder.
    pub dir: PathBuf,
    /// Sorted by name (natural order: `f2` before `f10`).
    pub frames: Vec<Frame>,
}

/// One frame: its name and the paths of its files (which need not exist).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// The RGB image's file stem.
    pub name: String,
    pub rgb: PathBuf,
    pub nir: PathBuf,
    /// Native: `annotations/<name>.json`; plantcentroids: the `label_sparse` PNG.
    pub annotation: PathBuf,
}

impl Sequence {
    /// The sequence id, e.g. `A-W4`.
    pub fn id(&self) -> &str {
        &self.meta.id
    }

    /// Weeks after germination: from `sequence.json`, else parsed from the id (`A-W4` → 4).
    pub fn weeks(&self) -> Option<u32> {
        self.meta
            .weeks_after_germination
            .or_else(|| parse_weeks(&self.meta.id))
    }

    pub fn frame(&self, name: &str) -> Option<&Frame> {
        self.frames.iter().find(|f| f.name == name)
    }

    /// Whether `id` names this sequence: its id or its folder name, `A_W4` and `A-W4` alike.
    pub fn is_named(&self, id: &str) -> bool {
        sequence_ids_match(&self.meta.id, id)
            || self
                .dir
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| sequence_ids_match(n, id))
    }
}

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

    /// The ids of the sequences, `A-W4, B-W5`, for messages.
    pub fn sequence_ids(&self) -> String {
        self.sequences
            .iter()
            .map(Sequence::id)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The sequence called `id`, spelled `A-W4` or `A_W4`.
    pub fn sequence(&self, id: &str) -> Option<&Sequence> {
        self.sequences.iter().find(|s| s.is_named(id))
    }

    /// Plantcentroids datasets cannot be written.
    pub fn is_read_only(&self) -> bool {
        self.layout == Layout::PlantCentroids
    }

    pub fn frame_count(&self) -> usize {
        self.sequences.iter().map(|s| s.frames.len()).sum()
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
    let mut ann = ann.clone();
    let violations = check_annotation(&mut ann, meta, image_size);
    if !violations.is_empty() {
        return Err(DatasetError::Invalid {
            path: path.to_owned(),
            violations: Violations(violations),
        });
    }
    let value = schema::to_checked_value(FileKind::Frame, path, &ann)?;
    write_json(path, &value)
}

fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), DatasetError> {
    let write_error = |source| DatasetError::Write {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(write_error)?;
    }
    write_json_atomic(path, value).map_err(write_error)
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
    let mut ann: FrameAnnotation = schema::parse_file(FileKind::Frame, path)?;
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

pub(crate) fn size_of(size: ImageSize) -> crate::dataset::error::Size {
    crate::dataset::error::Size(size.width, size.height)
}

/// The dataset description a plantcentroids folder stands for: named after the folder, default
/// classes, no ground sampling distance, σ = 17 px, network downsampling 2.
pub fn plantcentroids_meta(root: &Path) -> DatasetMeta {
    DatasetMeta::new(&folder_name(root))
}

/// The sequence description of a plantcentroids sequence folder: id `A-W4` from `A_W4`, weeks
/// parsed from it.
pub fn plantcentroids_sequence_meta(dir: &Path) -> SequenceMeta {
    let id = canonical_sequence_id(&folder_name(dir));
    SequenceMeta {
        schema_version: crate::dataset::model::SCHEMA_VERSION,
        weeks_after_germination: parse_weeks(&id),
        id,
        date: None,
        field: None,
        notes: None,
        extra: Default::default(),
    }
}

pub fn folder_name(path: &Path) -> String {
    let resolved;
    let path = if path.file_name().is_none() {
        resolved = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_owned());
        resolved.as_path()
    } else {
        path
    };
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".to_owned())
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

/// Loads a predictions file: checked against the schema of its version, every number finite.
pub fn load_predictions(path: &Path) -> Result<Predictions, DatasetError> {
    let predictions: Predictions = schema::parse_file(FileKind::Predictions, path)?;
    let violations = check_predictions(&predictions);
    if violations.is_empty() {
        Ok(predictions)
    } else {
        Err(DatasetError::Invalid {
            path: path.to_owned(),
            violations: Violations(violations),
        })
    }
}

/// Saves a predictions file atomically, creating its folder; refuses (writing nothing) when a
/// number is not finite or the schema is not met.
pub fn save_predictions(path: &Path, predictions: &Predictions) -> Result<(), DatasetError> {
    let violations = check_predictions(predictions);
    if !violations.is_empty() {
        return Err(DatasetError::Invalid {
            path: path.to_owned(),
            violations: Violations(violations),
        });
    }
    let value = schema::to_checked_value(FileKind::Predictions, path, predictions)?;
    write_json(path, &value)
}

/// Every number of a predictions file is finite and the downsampling factor is positive.
pub fn check_predictions(predictions: &Predictions) -> Vec<Violation> {
    let mut violations = Vec::new();
    if !(predictions.downsample.is_finite() && predictions.downsample > 0.0) {
        violations.push(Violation::new(
            "/downsample",
            format!(
                "the downsampling factor must be a finite number above 0, not {}",
                predictions.downsample
            ),
        ));
    }
    for (i, sep) in predictions.seps.iter().enumerate() {
        for (key, v) in [("x", sep.x), ("y", sep.y), ("score", sep.score)] {
            if !v.is_finite() {
                violations.push(Violation::new(
                    format!("/seps/{i}/{key}"),
                    format!("{v} is not a finite number"),
                ));
            }
        }
    }
    violations
}
