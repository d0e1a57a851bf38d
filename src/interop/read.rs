//! Reading other tools' files: the options of an import, the context the format parsers share
//! (classes, plant ids, what was left out) and the walk over a file or a folder of them.

use std::path::{Path, PathBuf};

use super::{
    InteropError, InteropFormat, SequenceAnnotations, coco, cvat, known_classes, labelme,
    parse_error,
};
use crate::dataset::{ClassDef, DatasetMeta, GeometryKind};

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
    let files = list_files(input, format.extension(), format.file_per_frame())?;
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
            format.file_kind(),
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
