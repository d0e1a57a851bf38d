//! The dataset tree: a dataset's layout, its sequences and their frames with the paths of their
//! files, and the descriptions a plantcentroids folder stands for. Plain data: opening
//! ([`crate::dataset::load`]), scanning and checking build on it.

use std::path::{Path, PathBuf};

use crate::dataset::model::{DatasetMeta, SequenceMeta};
use crate::dataset::names::{canonical_sequence_id, parse_weeks, sequence_ids_match};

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
