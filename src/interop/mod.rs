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

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::dataset::{
    ClassDef, Dataset, DatasetError, DatasetMeta, Frame, FrameAnnotation, FrameStatus,
    GeometryKind, ImageSize, Plant, Sequence, Violation, check_annotation, save_annotation_file,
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
    /// Where each plant came from in the imported file, in the order of the plants (empty for
    /// an export).
    pub origins: Vec<ShapeOrigin>,
    /// The frame's RGB image on disk (exports: LabelMe's `imagePath` is relative to it).
    pub image_path: Option<PathBuf>,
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
                origins: Vec::new(),
                image_path: Some(frame.rgb.clone()),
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
                    let image_path = frame
                        .image_path
                        .as_deref()
                        .and_then(|image| path.parent().map(|dir| relative_path(dir, image)))
                        .unwrap_or_else(|| frame.image_file.clone());
                    let value = labelme::to_json(frame, &image_path);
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

/// `target` relative to the folder `from`, with `/` separators (LabelMe resolves `imagePath`
/// against the JSON file's folder); absolute where the two share no root. Written by hand: a
/// dozen lines over `Path::components`.
fn relative_path(from: &Path, target: &Path) -> String {
    let (Ok(from), Ok(target)) = (std::path::absolute(from), std::path::absolute(target)) else {
        return target.to_string_lossy().into_owned();
    };
    let from: Vec<_> = from.components().collect();
    let to: Vec<_> = target.components().collect();
    let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
    if common == 0 {
        return target.to_string_lossy().into_owned();
    }
    let mut parts: Vec<String> = vec!["..".to_owned(); from.len() - common];
    parts.extend(
        to.iter()
            .skip(common)
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    parts.join("/")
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

/// Reads annotations in `format` from `input`: a file, or a folder of them, strictly: the first
/// shape or file that cannot be imported is an error (see [`read_annotations_with`]).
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
    let options = ImportOptions {
        strict: true,
        ..ImportOptions::default()
    };
    Ok(read_annotations_with(format, input, sequence, meta, &options)?.sequences)
}

/// The largest annotation file read (a real one of 10^5 shapes is about 20 MB).
pub const MAX_INPUT_BYTES: u64 = 256 * 1024 * 1024;
/// The most vertices one polygon (or CVAT points shape) may have.
pub const MAX_VERTICES: usize = 1_000_000;

/// How an import treats what it cannot take.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ImportOptions {
    /// Refuse the whole import at the first shape, frame or file that cannot be imported
    /// (otherwise it is left out and listed).
    pub strict: bool,
    /// Replace a self-intersecting polygon by the simple polygon of largest area its outline
    /// encloses, and derive the SEP from that.
    pub repair_polygons: bool,
    /// Labels of the files to class names of the dataset, `(label, class)`.
    pub label_map: Vec<(String, String)>,
    /// Add a class for each unknown label (point or polygon after its first shape).
    pub add_classes: bool,
    pub coco_origin: coco::CocoOrigin,
}

/// A shape, frame or file left out of an import (or changed on the way in), and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShapeNote {
    /// The imported file.
    pub source: PathBuf,
    /// The shape's index in the file; `None` for a whole file or frame.
    pub shape: Option<usize>,
    pub label: String,
    pub reason: String,
}

impl std::fmt::Display for ShapeNote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.source.display())?;
        if let Some(i) = self.shape {
            write!(f, ": shape {i}")?;
            if !self.label.is_empty() {
                write!(f, " ({:?})", self.label)?;
            }
        }
        write!(f, ": {}", self.reason)
    }
}

/// What reading files found, besides the annotations.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadResult {
    pub sequences: Vec<SequenceAnnotations>,
    /// The dataset's description with the classes added by [`ImportOptions::add_classes`].
    pub meta: DatasetMeta,
    pub added_classes: Vec<String>,
    pub left_out: Vec<ShapeNote>,
    /// Shapes imported with a change (a repaired polygon, the largest of several rings).
    pub notes: Vec<ShapeNote>,
}

/// What the parsers share while reading: the options, the classes, and what was left out.
pub struct ReadContext<'a> {
    pub options: &'a ImportOptions,
    pub meta: DatasetMeta,
    pub added_classes: Vec<String>,
    pub left_out: Vec<ShapeNote>,
    pub notes: Vec<ShapeNote>,
}

impl<'a> ReadContext<'a> {
    pub fn new(options: &'a ImportOptions, meta: &DatasetMeta) -> Self {
        Self {
            options,
            meta: meta.clone(),
            added_classes: Vec::new(),
            left_out: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// The class `label` stands for: itself, mapped by `label_map`, or (with `add_classes`) a new
    /// class of the shape's geometry. An unknown label is an error naming the file.
    pub fn class_for(
        &mut self,
        label: &str,
        geometry: GeometryKind,
        path: &Path,
    ) -> Result<ClassDef, InteropError> {
        let name = self
            .options
            .label_map
            .iter()
            .find(|(from, _)| from == label)
            .map_or(label, |(_, to)| to.as_str());
        if let Some(class) = self.meta.class(name) {
            return Ok(class.clone());
        }
        if self.options.add_classes && !name.trim().is_empty() {
            let class = ClassDef::new(name, geometry, "#aaaaaa");
            self.meta.classes.push(class.clone());
            self.added_classes.push(name.to_owned());
            return Ok(class);
        }
        Err(InteropError::UnknownClass {
            class: name.to_owned(),
            known: known_classes(&self.meta),
            path: path.to_owned(),
        })
    }

    /// Refuses shapes of more than [`MAX_VERTICES`] vertices.
    pub fn check_vertex_count(&self, count: usize, path: &Path) -> Result<(), InteropError> {
        if count > MAX_VERTICES {
            return Err(parse_error(
                "import",
                path,
                format!("a shape of {count} vertices; at most {MAX_VERTICES} are read"),
            ));
        }
        Ok(())
    }

    /// Leaves a shape (or, with `shape` None, a file) out, or, when strict, returns `error`.
    pub fn leave_out(
        &mut self,
        path: &Path,
        shape: Option<usize>,
        label: &str,
        error: InteropError,
    ) -> Result<(), InteropError> {
        if self.options.strict {
            return Err(error);
        }
        self.left_out.push(ShapeNote {
            source: path.to_owned(),
            shape,
            label: label.to_owned(),
            reason: reason_of(&error, path),
        });
        Ok(())
    }

    /// Notes a shape imported with a change.
    pub fn note(&mut self, path: &Path, shape: Option<usize>, label: &str, reason: String) {
        self.notes.push(ShapeNote {
            source: path.to_owned(),
            shape,
            label: label.to_owned(),
            reason,
        });
    }
}

/// An error's message without the path it ends with (the report names the file once).
fn reason_of(error: &InteropError, path: &Path) -> String {
    let message = error.to_string();
    let suffix = format!(": {}", path.display());
    match message.strip_suffix(&suffix) {
        Some(reason) => reason.to_owned(),
        None => message,
    }
}

/// Plant ids of one frame: a file's own id where it is free, else the next one after the
/// largest so far. A set, so that a file of 10^5 plants takes linear time.
#[derive(Debug, Default)]
pub struct PlantIds {
    used: std::collections::HashSet<u64>,
    next: u64,
}

impl PlantIds {
    pub fn take(&mut self, wanted: Option<u64>) -> u64 {
        let id = match wanted {
            Some(id) if !self.used.contains(&id) => id,
            _ => {
                let mut id = self.next.max(1);
                while self.used.contains(&id) {
                    id += 1;
                }
                id
            }
        };
        self.used.insert(id);
        self.next = self.next.max(id.saturating_add(1));
        id
    }
}

/// [`read_annotations`] with options: shapes and files that cannot be imported are left out and
/// listed (unless `options.strict`).
pub fn read_annotations_with(
    format: InteropFormat,
    input: &Path,
    sequence: Option<&str>,
    meta: &DatasetMeta,
    options: &ImportOptions,
) -> Result<ReadResult, InteropError> {
    let ext = match format {
        InteropFormat::Cvat => "xml",
        _ => "json",
    };
    let files = list_files(input, ext, format == InteropFormat::Labelme)?;
    let mut ctx = ReadContext::new(options, meta);
    let mut out: Vec<SequenceAnnotations> = Vec::new();
    for path in files {
        let seqs = match read_one(format, &path, sequence, &mut ctx) {
            Ok(seqs) => seqs,
            Err(error) => {
                ctx.leave_out(&path, None, "", error)?;
                continue;
            }
        };
        for s in seqs {
            match out.iter_mut().find(|o| o.sequence == s.sequence) {
                Some(o) => o.frames.extend(s.frames),
                None => out.push(s),
            }
        }
    }
    Ok(ReadResult {
        sequences: out,
        meta: ctx.meta,
        added_classes: ctx.added_classes,
        left_out: ctx.left_out,
        notes: ctx.notes,
    })
}

fn read_one(
    format: InteropFormat,
    path: &Path,
    sequence: Option<&str>,
    ctx: &mut ReadContext<'_>,
) -> Result<Vec<SequenceAnnotations>, InteropError> {
    let read_error = |source| InteropError::Read {
        path: path.to_owned(),
        source,
    };
    let len = std::fs::metadata(path).map_err(read_error)?.len();
    if len > MAX_INPUT_BYTES {
        return Err(parse_error(
            "import",
            path,
            format!(
                "the file has {len} bytes; at most {MAX_INPUT_BYTES} are read (split it per sequence)"
            ),
        ));
    }
    let bytes = std::fs::read(path).map_err(read_error)?;
    let read = String::from_utf8(bytes).map_err(|e| {
        parse_error(
            match format {
                InteropFormat::Labelme => "LabelMe JSON",
                InteropFormat::Coco => "COCO JSON",
                InteropFormat::Cvat => "CVAT 1.1 XML",
            },
            path,
            format!("the file is not UTF-8 text ({e})"),
        )
    })?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(match format {
        InteropFormat::Labelme => {
            let folder = path.parent().map(stem_of_dir).unwrap_or_default();
            let seq_name = sequence.map_or(folder, str::to_owned);
            let frame = labelme::from_json(&read, path, ctx)?;
            vec![SequenceAnnotations {
                sequence: seq_name,
                frames: vec![frame],
            }]
        }
        InteropFormat::Coco => vec![coco::from_json(&read, path, ctx, sequence, &stem)?],
        InteropFormat::Cvat => vec![cvat::from_xml(&read, path, ctx, sequence, &stem)?],
    })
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

/// Matches imported annotations to `dataset`'s frames (by sequence id and image file stem, or by
/// the name a frame's image had when it was added, `IMG_0001_rgb.tif`) and checks each (classes,
/// polygons, SEPs inside the image, the image size equal to the frame's), strictly: the first
/// problem is an error. Writes nothing; `source` is named in the messages.
pub fn prepare_import(
    dataset: &Dataset,
    sequences: &[SequenceAnnotations],
    source: &Path,
) -> Result<Vec<PreparedFrame>, InteropError> {
    let options = ImportOptions {
        strict: true,
        ..ImportOptions::default()
    };
    Ok(prepare_import_with(dataset, &dataset.meta, sequences, source, &options)?.frames)
}

/// What [`prepare_import_with`] made of the annotations read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prepared {
    pub frames: Vec<PreparedFrame>,
    pub left_out: Vec<ShapeNote>,
    pub notes: Vec<ShapeNote>,
}

/// Frames of a sequence by the file names their images had when added (`sequence.json`'s
/// `source_images`), and by those names' stems.
fn frames_by_source_name(seq: &Sequence) -> HashMap<String, String> {
    let mut names = HashMap::new();
    let Some(map) = seq
        .meta
        .extra
        .get(crate::ingest::SOURCE_IMAGES_KEY)
        .and_then(serde_json::Value::as_object)
    else {
        return names;
    };
    for (frame, files) in map {
        for file in files
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|f| f.as_str())
        {
            names.insert(file.to_owned(), frame.clone());
            if let Some(stem) = Path::new(file).file_stem() {
                names.insert(stem.to_string_lossy().into_owned(), frame.clone());
            }
        }
    }
    names
}

/// [`prepare_import`] with options: unless strict, a frame naming no frame of the dataset, a
/// frame of another size, and each plant that fails the checks are left out and listed; with
/// `repair_polygons` a self-intersecting polygon is replaced by its largest simple loop.
/// `meta` is the dataset's description with any classes the read added.
pub fn prepare_import_with(
    dataset: &Dataset,
    meta: &DatasetMeta,
    sequences: &[SequenceAnnotations],
    source: &Path,
    options: &ImportOptions,
) -> Result<Prepared, InteropError> {
    let mut ctx = ReadContext::new(options, meta);
    let known_seqs = dataset.sequence_ids();
    let mut out = Prepared::default();
    let mut seen: HashMap<(String, String), usize> = HashMap::new();
    for seq_ann in sequences {
        let Some(seq) = dataset.sequence(&seq_ann.sequence) else {
            let unknown = |path: &Path| InteropError::UnknownSequence {
                sequence: seq_ann.sequence.clone(),
                known: known_seqs.clone(),
                path: path.to_owned(),
            };
            for entry in &seq_ann.frames {
                ctx.leave_out(&entry.source, None, "", unknown(&entry.source))?;
            }
            if seq_ann.frames.is_empty() {
                ctx.leave_out(source, None, "", unknown(source))?;
            }
            continue;
        };
        let by_source = frames_by_source_name(seq);
        for entry in &seq_ann.frames {
            let frame = seq.frame(&entry.frame).or_else(|| {
                by_source
                    .get(&entry.image_file)
                    .or_else(|| by_source.get(&entry.frame))
                    .and_then(|name| seq.frame(name))
            });
            let Some(frame) = frame else {
                let error = InteropError::UnknownFrame {
                    sequence: seq.id().to_owned(),
                    frame: entry.frame.clone(),
                    image: entry.image_file.clone(),
                    path: entry.source.clone(),
                };
                ctx.leave_out(&entry.source, None, "", error)?;
                continue;
            };
            let image = match crate::dataset::frame_image::read_png_size(&frame.rgb, "RGB image") {
                Ok(image) => image,
                Err(error) => {
                    ctx.leave_out(&entry.source, None, "", error.into())?;
                    continue;
                }
            };
            let key = (seq.id().to_owned(), frame.name.clone());
            if let Some(&earlier) = seen.get(&key) {
                let plants = out
                    .frames
                    .get(earlier)
                    .map_or(0, |f: &PreparedFrame| f.annotation.plants.len());
                let error = parse_error(
                    "import",
                    source,
                    format!(
                        "frame {}/{} is annotated twice (image {:?}; the first had {plants} plants)",
                        seq.id(),
                        frame.name,
                        entry.image_file,
                    ),
                );
                ctx.leave_out(&entry.source, None, "", error)?;
                continue;
            }
            let mut ann = entry.annotation.clone();
            let mut origins = entry.origins.clone();
            if options.repair_polygons {
                repair_polygons(&mut ann, &origins, &entry.source, &mut ctx);
            }
            let frame_id = format!("{}/{}", seq.id(), frame.name);
            let violations = check_annotation(&mut ann, Some(meta), Some(image));
            if !violations.is_empty() {
                let invalid = InteropError::Invalid {
                    frame: frame_id.clone(),
                    path: entry.source.clone(),
                    violations: violations.clone(),
                };
                if options.strict {
                    return Err(invalid);
                }
                let mut bad_plants: Vec<(usize, Vec<String>)> = Vec::new();
                let mut whole_frame = false;
                for v in &violations {
                    let plant = v
                        .pointer
                        .strip_prefix("/plants/")
                        .and_then(|rest| rest.split('/').next())
                        .and_then(|i| i.parse::<usize>().ok());
                    match plant {
                        Some(i) => match bad_plants.iter_mut().find(|(k, _)| *k == i) {
                            Some((_, reasons)) => reasons.push(v.message.clone()),
                            None => bad_plants.push((i, vec![v.message.clone()])),
                        },
                        None => whole_frame = true,
                    }
                }
                if whole_frame {
                    ctx.leave_out(&entry.source, None, "", invalid)?;
                    continue;
                }
                bad_plants.sort_by_key(|(i, _)| std::cmp::Reverse(*i));
                let mut notes = Vec::new();
                for (i, reasons) in &bad_plants {
                    if *i < ann.plants.len() {
                        ann.plants.remove(*i);
                    }
                    let origin = if *i < origins.len() {
                        origins.remove(*i)
                    } else {
                        ShapeOrigin::default()
                    };
                    notes.push(ShapeNote {
                        source: entry.source.clone(),
                        shape: Some(origin.index),
                        label: origin.label,
                        reason: format!("frame {frame_id}: {}", reasons.join("; ")),
                    });
                }
                notes.reverse();
                ctx.left_out.extend(notes);
                if ann.plants.is_empty() {
                    // Every shape of the frame was left out: importing it empty would mark a
                    // frame with plants as done without any.
                    continue;
                }
                let again = check_annotation(&mut ann, Some(meta), Some(image));
                if !again.is_empty() {
                    ctx.leave_out(
                        &entry.source,
                        None,
                        "",
                        InteropError::Invalid {
                            frame: frame_id,
                            path: entry.source.clone(),
                            violations: again,
                        },
                    )?;
                    continue;
                }
            }
            seen.insert(key, out.frames.len());
            out.frames.push(PreparedFrame {
                sequence: seq.id().to_owned(),
                frame: frame.name.clone(),
                path: frame.annotation.clone(),
                annotation: ann,
                image,
            });
        }
    }
    out.left_out = ctx.left_out;
    out.notes = ctx.notes;
    Ok(out)
}

/// Replaces each self-intersecting polygon of `ann` by its largest simple loop, noting it.
fn repair_polygons(
    ann: &mut FrameAnnotation,
    origins: &[ShapeOrigin],
    source: &Path,
    ctx: &mut ReadContext<'_>,
) {
    for (i, plant) in ann.plants.iter_mut().enumerate() {
        let Some(ring) = &plant.polygon else { continue };
        let Err(crate::geometry::PolygonError::SelfIntersecting { .. }) =
            crate::geometry::polygon_sep_of(ring)
        else {
            continue;
        };
        let Some(repaired) = crate::geometry::largest_simple_loop(ring) else {
            continue;
        };
        let origin = origins.get(i).cloned().unwrap_or_default();
        ctx.note(
            source,
            Some(origin.index),
            &origin.label,
            format!(
                "the self-intersecting polygon of {} vertices is replaced by its largest simple \
                 loop ({} vertices)",
                ring.len(),
                repaired.len()
            ),
        );
        plant.polygon = Some(repaired);
    }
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
    save_prepared(&dataset.meta, &todo, overwrite)
}

/// What an import did and what it left out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    pub summary: ImportSummary,
    pub left_out: Vec<ShapeNote>,
    pub notes: Vec<ShapeNote>,
    pub added_classes: Vec<String>,
}

impl ImportReport {
    /// 0: everything imported; 1: some left out (and listed); 2: nothing imported.
    pub fn exit_code(&self) -> u8 {
        if self.summary.frames == 0 {
            2
        } else if self.left_out.is_empty() {
            0
        } else {
            1
        }
    }
}

/// Reads `input` and imports what can be imported into `dataset` (see [`read_annotations_with`]
/// and [`prepare_import_with`]); with `add_classes`, new classes are saved to `dataset.json`
/// first. Frames that already have an annotation file are refused unless `overwrite`; a strict
/// import writes nothing unless everything passes.
pub fn import_with(
    dataset: &Dataset,
    format: InteropFormat,
    input: &Path,
    sequence: Option<&str>,
    overwrite: bool,
    options: &ImportOptions,
) -> Result<ImportReport, InteropError> {
    let read = read_annotations_with(format, input, sequence, &dataset.meta, options)?;
    let prepared = prepare_import_with(dataset, &read.meta, &read.sequences, input, options)?;
    let mut left_out = read.left_out;
    left_out.extend(prepared.left_out);
    let mut notes = read.notes;
    notes.extend(prepared.notes);
    let used: std::collections::HashSet<&str> = prepared
        .frames
        .iter()
        .flat_map(|f| f.annotation.plants.iter().map(|p| p.class.as_str()))
        .collect();
    let mut meta = dataset.meta.clone();
    let mut added = Vec::new();
    for name in &read.added_classes {
        if used.contains(name.as_str())
            && let Some(class) = read.meta.class(name)
        {
            meta.classes.push(class.clone());
            added.push(name.clone());
        }
    }
    if !prepared.frames.is_empty() {
        check_overwrite(&prepared.frames, overwrite)?;
        if !added.is_empty() {
            crate::dataset::save_dataset_meta(&dataset.root, &meta)?;
        }
    }
    let summary = save_prepared(&meta, &prepared.frames, overwrite)?;
    Ok(ImportReport {
        summary,
        left_out,
        notes,
        added_classes: added,
    })
}

fn check_overwrite(todo: &[PreparedFrame], overwrite: bool) -> Result<(), InteropError> {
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
    Ok(())
}

fn save_prepared(
    meta: &DatasetMeta,
    todo: &[PreparedFrame],
    overwrite: bool,
) -> Result<ImportSummary, InteropError> {
    check_overwrite(todo, overwrite)?;
    let mut summary = ImportSummary::default();
    for f in todo {
        save_annotation_file(&f.path, &f.annotation, Some(meta), Some(f.image))?;
        summary.frames += 1;
        summary.plants += f.annotation.plants.len();
    }
    Ok(summary)
}
