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
pub mod labelme;

use std::path::{Path, PathBuf};

use crate::dataset::{
    Dataset, DatasetError, DatasetMeta, Frame, FrameAnnotation, FrameStatus, ImageSize, Plant,
    Sequence, Violation, check_annotation, save_annotation_file,
};

/// The formats we speak.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum InteropFormat {
    Labelme,
    Coco,
    Cvat,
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
}

/// The frames of one sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceAnnotations {
    pub sequence: String,
    pub frames: Vec<FrameEntry>,
}

/// Everything that can go wrong converting. Messages put the path last.
#[derive(Debug, thiserror::Error)]
pub enum InteropError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("cannot read: {source}: {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write: {source}: {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("not valid {format}: {message}: {}", path.display())]
    Parse {
        format: &'static str,
        message: String,
        path: PathBuf,
    },
    #[error("unsupported {format} shape {shape:?} (label {label:?}); only {supported} are supported: {}", path.display())]
    UnsupportedShape {
        format: &'static str,
        shape: String,
        label: String,
        supported: &'static str,
        path: PathBuf,
    },
    #[error("unknown class {class:?}: the dataset defines {known}: {}", path.display())]
    UnknownClass {
        class: String,
        known: String,
        path: PathBuf,
    },
    #[error("frame {frame}: {}: {}", violations.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "), path.display())]
    Invalid {
        /// `<sequence>/<frame>`.
        frame: String,
        /// The imported file the frame came from.
        path: PathBuf,
        violations: Vec<Violation>,
    },
    #[error("no sequence {sequence:?} in the dataset (from {}); it has {known}", path.display())]
    UnknownSequence {
        sequence: String,
        known: String,
        path: PathBuf,
    },
    #[error("no frame {frame:?} in sequence {sequence} (image {image:?} in {})", path.display())]
    UnknownFrame {
        sequence: String,
        frame: String,
        image: String,
        path: PathBuf,
    },
    #[error("{count} frame(s) already have annotations (first: {}); pass overwrite to replace them", first.display())]
    WouldOverwrite { count: usize, first: PathBuf },
    #[error("the output folder exists and is not empty: {}", path.display())]
    OutputNotEmpty { path: PathBuf },
}

pub(crate) fn parse_error(
    format: &'static str,
    path: &Path,
    message: impl ToString,
) -> InteropError {
    InteropError::Parse {
        format,
        message: message.to_string(),
        path: path.to_owned(),
    }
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

/// Every sequence of the dataset with all its frames' annotations (frames without an
/// annotation file are unlabelled and included).
pub fn collect(dataset: &Dataset) -> Result<Vec<SequenceAnnotations>, InteropError> {
    collect_with(dataset, &|seq, frame| {
        dataset.load_annotation(seq, frame).map_err(Into::into)
    })
}

/// [`collect`] with the annotations from `load` (the workbench's, in memory).
pub fn collect_with(
    dataset: &Dataset,
    load: &dyn Fn(&Sequence, &Frame) -> Result<FrameAnnotation, InteropError>,
) -> Result<Vec<SequenceAnnotations>, InteropError> {
    let mut out = Vec::new();
    for seq in &dataset.sequences {
        let mut frames = Vec::new();
        for frame in &seq.frames {
            let annotation = load(seq, frame)?;
            let image_file = frame
                .rgb
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("{}.png", frame.name));
            frames.push(FrameEntry {
                frame: frame.name.clone(),
                image_file,
                annotation,
                source: frame.annotation.clone(),
            });
        }
        out.push(SequenceAnnotations {
            sequence: seq.id().to_owned(),
            frames,
        });
    }
    Ok(out)
}

/// Writes the dataset's annotations in `format` into `out` (which must be new or empty):
/// LabelMe `out/<sequence>/<frame>.json`, COCO `out/<sequence>.json`, CVAT `out/<sequence>.xml`.
/// Returns the files written.
pub fn export_dataset(
    dataset: &Dataset,
    format: InteropFormat,
    out: &Path,
) -> Result<Vec<PathBuf>, InteropError> {
    if out.exists()
        && std::fs::read_dir(out)
            .map_err(|source| InteropError::Read {
                path: out.to_owned(),
                source,
            })?
            .next()
            .is_some()
    {
        return Err(InteropError::OutputNotEmpty {
            path: out.to_owned(),
        });
    }
    let sequences = collect(dataset)?;
    write_sequences(&sequences, &dataset.meta, format, out)
}

/// Writes `sequences` in `format` into `out` (as [`export_dataset`] does; `out` is not checked
/// for other content here). Returns the files written.
pub fn write_sequences(
    sequences: &[SequenceAnnotations],
    meta: &DatasetMeta,
    format: InteropFormat,
    out: &Path,
) -> Result<Vec<PathBuf>, InteropError> {
    let mut files = Vec::new();
    for seq in sequences {
        match format {
            InteropFormat::Labelme => {
                for frame in &seq.frames {
                    let path = out
                        .join(&seq.sequence)
                        .join(format!("{}.json", frame.frame));
                    let value = labelme::to_json(frame);
                    write_bytes(&path, &json_bytes(&value))?;
                    files.push(path);
                }
            }
            InteropFormat::Coco => {
                let path = out.join(format!("{}.json", seq.sequence));
                write_bytes(&path, &json_bytes(&coco::to_json(seq, meta)))?;
                files.push(path);
            }
            InteropFormat::Cvat => {
                let path = out.join(format!("{}.xml", seq.sequence));
                write_bytes(&path, cvat::to_xml(seq, meta).as_bytes())?;
                files.push(path);
            }
        }
    }
    Ok(files)
}

fn json_bytes(value: &serde_json::Value) -> Vec<u8> {
    let mut bytes = serde_json::to_vec_pretty(value).unwrap_or_default();
    bytes.push(b'\n');
    bytes
}

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), InteropError> {
    let err = |source| InteropError::Write {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    crate::dataset::io::write_atomic(path, bytes).map_err(err)
}

/// Reads annotations in `format` from `input`: a file, or a folder of them.
///
/// LabelMe: a `.json` file, or a folder of them (and of sequence folders of them); the
/// sequence is `sequence` if given, else the file's folder name. COCO and CVAT: a file, or a
/// folder of `.json` / `.xml` files; the sequence is `sequence` if given, else the one the file
/// names (`info.stemmark_sequence`, the CVAT task name), else the file's stem.
pub fn read_annotations(
    format: InteropFormat,
    input: &Path,
    sequence: Option<&str>,
    meta: &DatasetMeta,
) -> Result<Vec<SequenceAnnotations>, InteropError> {
    let ext = match format {
        InteropFormat::Cvat => "xml",
        _ => "json",
    };
    let files = list_files(input, ext, format == InteropFormat::Labelme)?;
    let mut out: Vec<SequenceAnnotations> = Vec::new();
    for path in files {
        let read = std::fs::read_to_string(&path).map_err(|source| InteropError::Read {
            path: path.clone(),
            source,
        })?;
        let stem = |p: &Path| {
            p.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        let seqs = match format {
            InteropFormat::Labelme => {
                let folder = path.parent().map(stem_of_dir).unwrap_or_default();
                let seq_name = sequence.map_or(folder, str::to_owned);
                let frame = labelme::from_json(&read, &path, meta)?;
                vec![SequenceAnnotations {
                    sequence: seq_name,
                    frames: vec![frame],
                }]
            }
            InteropFormat::Coco => {
                vec![coco::from_json(&read, &path, meta, sequence, &stem(&path))?]
            }
            InteropFormat::Cvat => {
                vec![cvat::from_xml(&read, &path, meta, sequence, &stem(&path))?]
            }
        };
        for s in seqs {
            match out.iter_mut().find(|o| o.sequence == s.sequence) {
                Some(o) => o.frames.extend(s.frames),
                None => out.push(s),
            }
        }
    }
    Ok(out)
}

fn stem_of_dir(dir: &Path) -> String {
    crate::dataset::load::folder_name(dir)
}

fn list_files(input: &Path, ext: &str, recurse: bool) -> Result<Vec<PathBuf>, InteropError> {
    if input.is_file() {
        return Ok(vec![input.to_owned()]);
    }
    let mut files = Vec::new();
    let entries = std::fs::read_dir(input).map_err(|source| InteropError::Read {
        path: input.to_owned(),
        source,
    })?;
    for entry in entries.filter_map(|e| e.ok()) {
        let path = entry.path();
        if path.is_dir() && recurse {
            files.extend(list_files(&path, ext, false)?);
        } else if path.extension().is_some_and(|e| e == ext) {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ImportSummary {
    pub frames: usize,
    pub plants: usize,
}

/// One imported frame, checked and ready to be saved.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedFrame {
    pub sequence: String,
    pub frame: String,
    /// The frame's annotation file (it may not exist yet).
    pub path: PathBuf,
    pub annotation: FrameAnnotation,
    pub image: ImageSize,
}

/// Matches imported annotations to `dataset`'s frames (by sequence id and image file stem) and
/// checks each (classes, polygons, SEPs inside the image, the image size equal to the frame's).
/// Writes nothing; `source` is named in the messages.
pub fn prepare_import(
    dataset: &Dataset,
    sequences: &[SequenceAnnotations],
    source: &Path,
) -> Result<Vec<PreparedFrame>, InteropError> {
    let known_seqs = dataset.sequence_ids();
    let mut todo = Vec::new();
    for seq_ann in sequences {
        let Some(seq) = dataset.sequence(&seq_ann.sequence) else {
            return Err(InteropError::UnknownSequence {
                sequence: seq_ann.sequence.clone(),
                known: known_seqs.clone(),
                path: source.to_owned(),
            });
        };
        for entry in &seq_ann.frames {
            let Some(frame) = seq.frame(&entry.frame) else {
                return Err(InteropError::UnknownFrame {
                    sequence: seq.id().to_owned(),
                    frame: entry.frame.clone(),
                    image: entry.image_file.clone(),
                    path: source.to_owned(),
                });
            };
            let image = crate::dataset::frame_image::read_png_size(&frame.rgb, "RGB image")?;
            let mut ann = entry.annotation.clone();
            let violations = check_annotation(&mut ann, Some(&dataset.meta), Some(image));
            if !violations.is_empty() {
                return Err(InteropError::Invalid {
                    frame: format!("{}/{}", seq.id(), frame.name),
                    path: entry.source.clone(),
                    violations,
                });
            }
            if let Some(earlier) = todo
                .iter()
                .find(|f: &&PreparedFrame| f.sequence == seq.id() && f.frame == frame.name)
            {
                return Err(parse_error(
                    "import",
                    source,
                    format!(
                        "frame {}/{} is annotated twice (image {:?}; the first had {} plants)",
                        earlier.sequence,
                        earlier.frame,
                        entry.image_file,
                        earlier.annotation.plants.len()
                    ),
                ));
            }
            todo.push(PreparedFrame {
                sequence: seq.id().to_owned(),
                frame: frame.name.clone(),
                path: frame.annotation.clone(),
                annotation: ann,
                image,
            });
        }
    }
    Ok(todo)
}

/// Saves imported annotations into `dataset`'s frames ([`prepare_import`] checks them first);
/// frames that already have an annotation file are refused unless `overwrite`. Nothing is
/// written unless everything passes.
pub fn import_into(
    dataset: &Dataset,
    sequences: &[SequenceAnnotations],
    overwrite: bool,
    source: &Path,
) -> Result<ImportSummary, InteropError> {
    let todo = prepare_import(dataset, sequences, source)?;
    let existing: Vec<&PathBuf> = todo
        .iter()
        .map(|f| &f.path)
        .filter(|p| p.exists())
        .collect();
    if !overwrite && let Some(first) = existing.first() {
        return Err(InteropError::WouldOverwrite {
            count: existing.len(),
            first: (*first).clone(),
        });
    }
    let mut summary = ImportSummary::default();
    for f in &todo {
        save_annotation_file(&f.path, &f.annotation, Some(&dataset.meta), Some(f.image))?;
        summary.frames += 1;
        summary.plants += f.annotation.plants.len();
    }
    Ok(summary)
}
