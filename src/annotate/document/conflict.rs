//! Save conflicts (a frame's file changed on disk by another program): keep this session's
//! version, reload the file's, or keep both.

use super::Document;
use crate::annotate::{Fingerprint, FrameKey};
use crate::dataset::{Dataset, FrameAnnotation};

/// How a save conflict (the file changed on disk by another program) is resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resolution {
    /// Keep the version in memory and overwrite the file.
    KeepMine,
    /// Drop the version in memory and read the file again (its undo history goes too).
    Reload,
    /// The union of both: every plant of the version in memory, and every plant of the file
    /// with no plant of the memory's within [`KEEP_BOTH_MERGE_PX`] (one undo step), written
    /// over the file.
    KeepBoth,
}

/// Plants of the two versions whose SEPs are this close (full-resolution pixels) are one plant
/// in [`Resolution::KeepBoth`].
pub const KEEP_BOTH_MERGE_PX: f64 = 1.0;

/// `mine` with the plants of `theirs` that it lacks (no SEP of `mine` within
/// [`KEEP_BOTH_MERGE_PX`]), those given new ids after `mine`'s.
pub fn union_of_plants(mine: &FrameAnnotation, theirs: &FrameAnnotation) -> FrameAnnotation {
    let mut union = mine.clone();
    for plant in &theirs.plants {
        let sep = plant.sep_point();
        let known = mine
            .plants
            .iter()
            .any(|p| p.sep_point().distance(sep) <= KEEP_BOTH_MERGE_PX);
        if !known {
            let mut plant = plant.clone();
            plant.id = union.next_plant_id();
            union.plants.push(plant);
        }
    }
    union
}

impl Resolution {
    /// Whether resolving reads the frame's file ([`DiskVersion`]): reloading and keeping both do.
    pub fn reads_the_file(self) -> bool {
        !matches!(self, Self::KeepMine)
    }
}

/// A frame's file as it is on disk, read for [`Resolution::Reload`] and [`Resolution::KeepBoth`]:
/// its fingerprint (taken first, so a file changed between the two reads shows up as a conflict
/// again rather than being overwritten) and its annotation, or why it did not load. Reading it
/// touches the disk: a front end reads it on another thread ([`DiskVersion::read`]) and resolves
/// with [`Document::resolve_conflict_with`].
#[derive(Clone, Debug)]
pub struct DiskVersion {
    fingerprint: Option<Fingerprint>,
    annotation: Result<FrameAnnotation, String>,
}

impl DiskVersion {
    /// Reads the file of `key` in `dataset`; `None` when the dataset has no such frame.
    pub fn read(dataset: &Dataset, key: &FrameKey) -> Option<Self> {
        let sequence = dataset.sequence(&key.sequence)?;
        let frame = sequence.frame(&key.frame)?;
        let fingerprint = Fingerprint::of_file(&frame.annotation).ok().flatten();
        let annotation = dataset
            .load_annotation(sequence, frame)
            .map_err(|e| e.to_string());
        Some(Self {
            fingerprint,
            annotation,
        })
    }
}

impl Document {
    /// Resolves a conflict: keep this session's version (overwrite the file), reload the file, or
    /// keep both, with the file as [`DiskVersion::read`] read it on another thread (`None`: the
    /// dataset has no such frame, or the resolution reads nothing); it touches no file itself.
    pub fn resolve_conflict_with(
        &mut self,
        key: &FrameKey,
        resolution: Resolution,
        disk: Option<DiskVersion>,
    ) {
        self.conflicts.retain(|k| k != key);
        if self.autosave.is_none() {
            return;
        }
        match resolution {
            Resolution::KeepMine => {
                // Handed over again: a conflict found by a check has nothing pending to write.
                self.changed(key);
                if let Some(autosave) = &self.autosave {
                    autosave.overwrite(key);
                }
            }
            Resolution::KeepBoth => {
                let Some(Ok(mine)) = self.annotations.get(key).cloned() else {
                    return;
                };
                let union = match disk.map(|d| d.annotation) {
                    Some(Ok(theirs)) => union_of_plants(&mine, &theirs),
                    // The file does not load (or is gone): there is nothing of theirs to keep.
                    _ => mine,
                };
                if !matches!(self.replace(key, union), Ok(true)) {
                    self.changed(key);
                }
                if let Some(autosave) = &self.autosave {
                    autosave.overwrite(key);
                }
            }
            Resolution::Reload => {
                let Some(autosave) = &self.autosave else {
                    return;
                };
                autosave.discard(key);
                let Some(disk) = disk else {
                    return;
                };
                autosave.loaded(key, disk.fingerprint);
                self.annotations.insert(key.clone(), disk.annotation);
                self.session.forget(key);
                self.unsaved.remove(key);
                self.revision += 1;
            }
        }
    }
}
