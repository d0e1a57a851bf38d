//! Finding a dataset's layout, sequences and frames on disk, noting every oddity on the way.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use crate::dataset::error::DatasetError;
use crate::dataset::model::{DatasetMeta, SequenceMeta};
use crate::dataset::names::{last_number, natural_cmp, plain_name_problem, sequence_ids_match};
use crate::dataset::schema::{self, FileKind};
use crate::dataset::tree::{
    Dataset, Frame, Layout, Sequence, folder_name, plantcentroids_meta,
    plantcentroids_sequence_meta,
};

/// Something found while scanning.
#[derive(Debug)]
pub(crate) enum Issue {
    /// Stops [`Dataset::open`]: a JSON file that does not load, a name that is not UTF-8, a
    /// folder that cannot be listed.
    Fatal(DatasetError),
    /// Only reported by validation: it does not stop the dataset from being used.
    Warning { path: PathBuf, message: String },
}

impl Issue {
    pub(crate) fn into_fatal(self) -> Option<DatasetError> {
        match self {
            Issue::Fatal(error) => Some(error),
            Issue::Warning { .. } => None,
        }
    }

    fn warning(path: &Path, message: impl Into<String>) -> Self {
        Issue::Warning {
            path: path.to_owned(),
            message: message.into(),
        }
    }
}

/// A dataset as far as it could be read, and what was wrong.
pub(crate) struct Scanned {
    pub dataset: Dataset,
    pub issues: Vec<Issue>,
    /// Whether `dataset.json` loaded (or the layout has none); when not, `dataset.meta` is a
    /// placeholder and its classes must not be held against the annotations.
    pub meta_loaded: bool,
}

const PC_RGB: &str = "rgb_undistorted";
const PC_NIR: &str = "nir";
const PC_LABEL: &str = "label_sparse";

/// Finds the layout of `path` and lists its sequences and frames. Fails only when `path` is no
/// dataset at all; everything else is an [`Issue`].
pub(crate) fn scan(path: &Path) -> Result<Scanned, DatasetError> {
    let metadata = std::fs::metadata(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            DatasetError::Missing {
                what: "dataset folder",
                path: path.to_owned(),
            }
        } else {
            DatasetError::Read {
                path: path.to_owned(),
                source,
            }
        }
    })?;
    let root = if metadata.is_file() {
        match (path.file_name(), path.parent()) {
            (Some(name), Some(parent)) if name == "dataset.json" => parent.to_owned(),
            _ => {
                return Err(DatasetError::NotADataset {
                    path: path.to_owned(),
                });
            }
        }
    } else {
        path.to_owned()
    };
    if root.join("dataset.json").is_file() {
        return Ok(scan_native(root));
    }
    if root.join(PC_RGB).is_dir() {
        return Ok(scan_plantcentroids(root.clone(), vec![root]));
    }
    let mut issues = Vec::new();
    let listing = list_dir(&root, &mut issues)?;
    let sequence_dirs: Vec<PathBuf> = listing
        .into_iter()
        .filter(|e| e.is_dir && e.path.join(PC_RGB).is_dir())
        .map(|e| e.path)
        .collect();
    if sequence_dirs.is_empty() {
        return Err(DatasetError::NotADataset { path: root });
    }
    let mut scanned = scan_plantcentroids(root, sequence_dirs);
    issues.append(&mut scanned.issues);
    scanned.issues = issues;
    Ok(scanned)
}

fn scan_native(root: PathBuf) -> Scanned {
    let mut issues = Vec::new();
    let (meta, meta_loaded) =
        match schema::parse_file::<DatasetMeta>(FileKind::Dataset, &root.join("dataset.json")) {
            Ok(meta) => (meta, true),
            Err(error) => {
                issues.push(Issue::Fatal(error));
                (DatasetMeta::new(&folder_name(&root)), false)
            }
        };
    if meta_loaded {
        check_classes(&meta, &root.join("dataset.json"), &mut issues);
    }
    let sequences_dir = root.join("sequences");
    let mut sequences = Vec::new();
    if sequences_dir.is_dir() {
        let entries = list_dir(&sequences_dir, &mut issues).unwrap_or_else(|error| {
            issues.push(Issue::Fatal(error));
            Vec::new()
        });
        for entry in entries.into_iter().filter(|e| e.is_dir) {
            sequences.push(scan_native_sequence(entry.path, &entry.name, &mut issues));
        }
    }
    Scanned {
        dataset: Dataset {
            root,
            layout: Layout::Native,
            meta,
            sequences,
        },
        issues,
        meta_loaded,
    }
}

/// Class names must be unique: annotations refer to classes by name.
fn check_classes(meta: &DatasetMeta, path: &Path, issues: &mut Vec<Issue>) {
    let mut seen = HashSet::new();
    for class in &meta.classes {
        if !seen.insert(class.name.as_str()) {
            issues.push(Issue::Fatal(DatasetError::Invalid {
                path: path.to_owned(),
                violations: crate::dataset::error::Violations(vec![
                    crate::dataset::error::Violation::new(
                        "/classes",
                        format!("class \"{}\" is defined twice", class.name),
                    ),
                ]),
            }));
        }
    }
}

fn scan_native_sequence(dir: PathBuf, folder: &str, issues: &mut Vec<Issue>) -> Sequence {
    let meta_path = dir.join("sequence.json");
    let meta = match schema::parse_file::<SequenceMeta>(FileKind::Sequence, &meta_path) {
        Ok(meta) => {
            if let Some(problem) = plain_name_problem(&meta.id) {
                // Every output folder of a sequence is named after its id: one that is not a
                // plain name would write outside them.
                issues.push(Issue::Fatal(DatasetError::Invalid {
                    path: meta_path.clone(),
                    violations: crate::dataset::error::Violations(vec![
                        crate::dataset::error::Violation::new(
                            "/id",
                            format!(
                                "sequence id {:?} {problem}: outputs are written into folders \
                                 named after it, so it must be a plain name such as A-W4",
                                meta.id
                            ),
                        ),
                    ]),
                }));
            } else if !sequence_ids_match(&meta.id, folder) {
                issues.push(Issue::warning(
                    &meta_path,
                    format!(
                        "sequence id \"{}\" does not match its folder name \"{folder}\"",
                        meta.id
                    ),
                ));
            }
            meta
        }
        Err(DatasetError::Missing { path, .. }) => {
            issues.push(Issue::Fatal(DatasetError::Missing {
                what: "sequence.json",
                path,
            }));
            plantcentroids_sequence_meta(&dir)
        }
        Err(error) => {
            issues.push(Issue::Fatal(error));
            plantcentroids_sequence_meta(&dir)
        }
    };
    check_inside(&dir.join("annotations"), &dir, issues);
    let frames = scan_frames(
        &FrameFolders {
            rgb: dir.join("rgb"),
            nir: dir.join("nir"),
            annotation: dir.join("annotations"),
            annotation_ext: "json",
            match_numbers: false,
        },
        issues,
    );
    Sequence { meta, dir, frames }
}

/// A warning when `folder` is a link to a place outside `sequence_dir`'s dataset: the workbench
/// writes annotations there, so edits would land outside the dataset.
fn check_inside(folder: &Path, sequence_dir: &Path, issues: &mut Vec<Issue>) {
    // The dataset root is two levels above the sequence folder (`<root>/sequences/<id>`).
    let Some(root) = sequence_dir.parent().and_then(Path::parent) else {
        return;
    };
    if let Some(target) = linked_outside(folder, root) {
        issues.push(Issue::warning(
            folder,
            format!(
                "is a link to {}, outside the dataset: edits made here are written there",
                target.display()
            ),
        ));
    }
}

/// Where `folder` leads when it is a link to a place outside `root`.
pub(crate) fn linked_outside(folder: &Path, root: &Path) -> Option<PathBuf> {
    let is_link = std::fs::symlink_metadata(folder).is_ok_and(|m| m.file_type().is_symlink());
    if !is_link {
        return None;
    }
    let target = std::fs::canonicalize(folder).ok()?;
    let root = std::fs::canonicalize(root).ok()?;
    (!target.starts_with(&root)).then_some(target)
}

/// The sequences whose `annotations/` folder is a link to a place outside the dataset, with
/// where it leads: edits of their frames would be written there.
pub fn annotations_linked_outside(dataset: &Dataset) -> Vec<(String, PathBuf)> {
    dataset
        .sequences
        .iter()
        .filter_map(|s| {
            let target = linked_outside(&s.dir.join("annotations"), &dataset.root)?;
            Some((s.id().to_owned(), target))
        })
        .collect()
}

fn scan_plantcentroids(root: PathBuf, sequence_dirs: Vec<PathBuf>) -> Scanned {
    let mut issues = Vec::new();
    let meta = plantcentroids_meta(&root);
    let sequences = sequence_dirs
        .into_iter()
        .map(|dir| {
            let frames = scan_frames(
                &FrameFolders {
                    rgb: dir.join(PC_RGB),
                    nir: dir.join(PC_NIR),
                    annotation: dir.join(PC_LABEL),
                    annotation_ext: "png",
                    match_numbers: true,
                },
                &mut issues,
            );
            Sequence {
                meta: plantcentroids_sequence_meta(&dir),
                dir,
                frames,
            }
        })
        .collect();
    Scanned {
        dataset: Dataset {
            root,
            layout: Layout::PlantCentroids,
            meta,
            sequences,
        },
        issues,
        meta_loaded: true,
    }
}

struct FrameFolders {
    rgb: PathBuf,
    nir: PathBuf,
    annotation: PathBuf,
    annotation_ext: &'static str,
    /// plantcentroids: when no file of the same name exists, pair files by the last number in
    /// their names (`rgb_0012.png` with `nir_0012.png`), if that number is unique in the folder.
    match_numbers: bool,
}

/// The frames of one sequence: one per RGB image, in natural order, with the NIR image and the
/// annotation of the same name. NIR images and annotations without an RGB image are noted.
fn scan_frames(folders: &FrameFolders, issues: &mut Vec<Issue>) -> Vec<Frame> {
    if !folders.rgb.is_dir() {
        issues.push(Issue::warning(
            &folders.rgb,
            "the sequence has no folder of RGB images",
        ));
        return Vec::new();
    }
    let rgb = files_with_ext(&folders.rgb, &FRAME_IMAGE_EXTS, issues);
    let nir = files_with_ext(&folders.nir, &FRAME_IMAGE_EXTS, issues);
    let annotations = files_with_ext(&folders.annotation, &[folders.annotation_ext], issues);
    let mut nir_index = Pairing::new(&nir, folders.match_numbers);
    let mut annotation_index = Pairing::new(&annotations, folders.match_numbers);
    let frames: Vec<Frame> = rgb
        .into_iter()
        .map(|(name, rgb)| Frame {
            nir: nir_index
                .take(&name)
                .unwrap_or_else(|| folders.nir.join(format!("{name}.png"))),
            annotation: annotation_index.take(&name).unwrap_or_else(|| {
                folders
                    .annotation
                    .join(format!("{name}.{}", folders.annotation_ext))
            }),
            name,
            rgb,
        })
        .collect();
    let rgb_folder = folders
        .rgb
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    for path in nir_index.unused() {
        issues.push(Issue::warning(
            &path,
            format!("NIR image without an RGB image of the same name in {rgb_folder}/"),
        ));
    }
    for path in annotation_index.unused() {
        issues.push(Issue::warning(
            &path,
            format!("annotation without an RGB image of the same name in {rgb_folder}/"),
        ));
    }
    frames
}

/// Looks files up by stem (or by number), remembering which were used.
struct Pairing<'a> {
    files: &'a [(String, PathBuf)],
    by_name: HashMap<&'a str, usize>,
    by_number: HashMap<String, usize>,
    used: Vec<bool>,
}

impl<'a> Pairing<'a> {
    fn new(files: &'a [(String, PathBuf)], match_numbers: bool) -> Self {
        let by_name = files
            .iter()
            .enumerate()
            .map(|(i, (name, _))| (name.as_str(), i))
            .collect();
        let mut by_number = HashMap::new();
        if match_numbers {
            let mut counts: HashMap<String, usize> = HashMap::new();
            for (name, _) in files {
                if let Some(n) = number_key(name) {
                    *counts.entry(n).or_default() += 1;
                }
            }
            for (i, (name, _)) in files.iter().enumerate() {
                if let Some(n) = number_key(name).filter(|n| counts.get(n) == Some(&1)) {
                    by_number.insert(n, i);
                }
            }
        }
        Self {
            files,
            by_name,
            by_number,
            used: vec![false; files.len()],
        }
    }

    fn take(&mut self, name: &str) -> Option<PathBuf> {
        let i = self
            .by_name
            .get(name)
            .copied()
            .or_else(|| number_key(name).and_then(|n| self.by_number.get(&n).copied()))?;
        let (_, path) = self.files.get(i)?;
        if let Some(used) = self.used.get_mut(i) {
            *used = true;
        }
        Some(path.clone())
    }

    fn unused(&self) -> Vec<PathBuf> {
        self.files
            .iter()
            .zip(&self.used)
            .filter(|(_, used)| !**used)
            .map(|((_, path), _)| path.clone())
            .collect()
    }
}

fn number_key(name: &str) -> Option<String> {
    let digits = last_number(name)?;
    let trimmed = digits.trim_start_matches('0');
    Some(if trimmed.is_empty() { "0" } else { trimmed }.to_owned())
}

/// The image files a frame folder holds: PNG, TIFF and JPEG, as the camera wrote them.
const FRAME_IMAGE_EXTS: [&str; 5] = crate::ingest::probe::IMAGE_EXTENSIONS;
/// Image formats that people put in frame folders by mistake: they are not read.
const OTHER_IMAGE_EXTS: [&str; 4] = ["bmp", "webp", "gif", "raw"];

/// `(stem, path)` of the files in `dir` whose extension is one of `exts` (any case), in natural
/// order. A missing folder has no files. Two files of one stem (`0001.png` and `0001.tif`) are
/// noted and the first in natural order of the full names is used.
fn files_with_ext(dir: &Path, exts: &[&str], issues: &mut Vec<Issue>) -> Vec<(String, PathBuf)> {
    if !dir.is_dir() {
        return Vec::new();
    }
    let entries = match list_dir(dir, issues) {
        Ok(entries) => entries,
        Err(error) => {
            issues.push(Issue::Fatal(error));
            return Vec::new();
        }
    };
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for entry in entries.into_iter().filter(|e| !e.is_dir) {
        let Some((stem, entry_ext)) = entry.name.rsplit_once('.') else {
            continue;
        };
        if exts.iter().any(|ext| entry_ext.eq_ignore_ascii_case(ext)) && !stem.is_empty() {
            if let Some((_, first)) = files.iter().find(|(s, _)| s == stem) {
                issues.push(Issue::warning(
                    &entry.path,
                    format!(
                        "a second image of frame {stem} ({} is used): this file is ignored",
                        first
                            .file_name()
                            .map(|n| n.to_string_lossy())
                            .unwrap_or_default()
                    ),
                ));
                continue;
            }
            files.push((stem.to_owned(), entry.path));
        } else if OTHER_IMAGE_EXTS
            .iter()
            .any(|other| entry_ext.eq_ignore_ascii_case(other))
        {
            issues.push(Issue::warning(
                &entry.path,
                format!(
                    "only PNG, TIFF and JPEG images are read: this .{entry_ext} file is ignored"
                ),
            ));
        }
    }
    files
}

pub(crate) struct Entry {
    pub name: String,
    pub path: PathBuf,
    pub is_dir: bool,
}

/// The entries of `dir` in natural order, hidden ones (`.name`, such as an interrupted save's
/// temporary file) left out. A name that is not UTF-8 becomes a fatal issue, not a silent skip.
pub(crate) fn list_dir(dir: &Path, issues: &mut Vec<Issue>) -> Result<Vec<Entry>, DatasetError> {
    let read_error = |source| DatasetError::Read {
        path: dir.to_owned(),
        source,
    };
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read_error)? {
        let entry = entry.map_err(read_error)?;
        let path = entry.path();
        let Ok(name) = entry.file_name().into_string() else {
            issues.push(Issue::Fatal(DatasetError::NonUtf8Name { path }));
            continue;
        };
        if name.starts_with('.') {
            continue;
        }
        // Follows symbolic links, so a linked sequence or image folder works.
        let is_dir = path.is_dir();
        entries.push(Entry { name, path, is_dir });
    }
    entries.sort_by(|a, b| natural_cmp(&a.name, &b.name));
    Ok(entries)
}
