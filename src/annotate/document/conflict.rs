//! Save conflicts (a frame's file changed on disk by another program): keep this session's
//! version, reload the file's, or keep both.

use super::Document;
use crate::annotate::{Fingerprint, FrameKey};
use crate::dataset::FrameAnnotation;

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

impl Document {
    /// Resolves a conflict: keep this session's version (overwrite the file) or reload the file.
    pub fn resolve_conflict(&mut self, key: &FrameKey, resolution: Resolution) {
        self.conflicts.retain(|k| k != key);
        if self.autosave.is_none() {
            return;
        }
        if resolution == Resolution::KeepMine {
            // Handed over again: a conflict found by a check has nothing pending to write.
            self.changed(key);
            if let Some(autosave) = &self.autosave {
                autosave.overwrite(key);
            }
            return;
        }
        if resolution == Resolution::KeepBoth {
            let theirs = self
                .dataset
                .sequence(&key.sequence)
                .and_then(|s| Some((s, s.frame(&key.frame)?)))
                .map(|(s, f)| self.dataset.load_annotation(s, f));
            let Some(Ok(mine)) = self.annotations.get(key).cloned() else {
                return;
            };
            let union = match theirs {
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
            return;
        }
        let Some(autosave) = &self.autosave else {
            return;
        };
        autosave.discard(key);
        let Some(sequence) = self.dataset.sequence(&key.sequence) else {
            return;
        };
        let Some(frame) = sequence.frame(&key.frame) else {
            return;
        };
        let fingerprint = Fingerprint::of_file(&frame.annotation).ok().flatten();
        let ann = self
            .dataset
            .load_annotation(sequence, frame)
            .map_err(|e| e.to_string());
        autosave.loaded(key, fingerprint);
        self.annotations.insert(key.clone(), ann);
        self.session.forget(key);
        self.unsaved.remove(key);
        self.revision += 1;
    }
}
