//! The editing core of the annotation workbench: edits, undo, autosave, the dataset lock, change
//! detection and proposals copied from the previous frame. No GUI toolkit here.
//!
//! [`Document`] is the editing service that does steps 1 to 6 and 9 for a front end: the
//! workbench opens one and calls it for every change. Underneath, in order:
//! 1. [`DatasetLock::acquire`] on the dataset root; on [`LockError::Held`] open read-only and
//!    show the error's message.
//! 2. [`changed_since_last_session`]: tell the user which annotation files another program
//!    changed since stemmark last had the dataset open.
//! 3. [`Autosave::for_dataset`]: starts the worker (and records the new baseline).
//! 4. Per frame: [`load_for_editing`], then [`Autosave::loaded`] with the fingerprint.
//! 5. Per user action: an [`Edit`] through [`Session::history`]`(key).apply(..)` (wrap drags in
//!    [`History::begin_interaction`] / [`History::end_interaction`]); show an [`EditError`] on the
//!    canvas; on success (or undo/redo) [`Autosave::save`].
//! 6. Every UI frame: [`Autosave::poll`] for [`SaveEvent`]s (failures, conflicts: offer
//!    [`Autosave::overwrite`] or [`Autosave::discard`] and reload).
//! 7. Copy from the previous frame: [`crate::registration::estimate_shift`] on the two NIR
//!    images, [`proposals_from_previous`], [`without_duplicates`]; accepted ones via
//!    [`Edit::AddPlants`].
//! 8. Ground-truth overlay: [`OverlayDistances`] once per change of the SEPs, then
//!    [`OverlayDistances::likelihood`] for every σ the slider takes.
//! 9. On exit: [`Autosave::flush`], and ask the user about what its report lists.

pub mod autosave;
pub mod changes;
pub mod copy;
pub mod document;
pub mod edit;
pub mod history;
pub mod lock;
pub mod overlay;
pub mod recovery;

pub use autosave::{
    Autosave, AutosaveError, AutosaveOptions, FlushReport, SaveEvent, SaveProblem, Target,
};
pub use changes::{
    ChangeState, Fingerprint, annotation_files, changed_files, changed_since_last_session,
};
pub use copy::{proposals_from_previous, without_duplicates};
pub use document::{
    DiskVersion, Document, DocumentError, KEEP_BOTH_MERGE_PX, Rescan, Resolution, Snapshot,
    kept_versions, union_of_plants,
};
pub use edit::{Applied, Edit, EditError, PROPOSAL_KEY, apply, is_proposal, plant_geometry};
pub use history::{DEFAULT_UNDO_LIMIT, History, Session};
pub use lock::{DatasetLock, LOCK_FILE_NAME, LockError, LockHolder};
pub use overlay::{OverlayDistances, default_overlay_sigma_px, overlay_likelihood};

/// Identifies one frame of a dataset: a sequence id (`A-W4`) and a frame name (the image stem).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FrameKey {
    pub sequence: String,
    pub frame: String,
}

impl FrameKey {
    pub fn new(sequence: &str, frame: &str) -> Self {
        Self {
            sequence: sequence.to_owned(),
            frame: frame.to_owned(),
        }
    }
}

impl std::fmt::Display for FrameKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.sequence, self.frame)
    }
}

/// Loads a frame's annotation for editing, with the fingerprint of its file for the autosave
/// worker's conflict check ([`Autosave::loaded`]). The fingerprint is taken first, so a file
/// changed between the two reads shows up as a conflict rather than being overwritten.
pub fn load_for_editing(
    dataset: &crate::dataset::Dataset,
    sequence: &crate::dataset::Sequence,
    frame: &crate::dataset::Frame,
) -> Result<(crate::dataset::FrameAnnotation, Option<Fingerprint>), crate::dataset::DatasetError> {
    let fingerprint = Fingerprint::of_file(&frame.annotation).map_err(|source| {
        crate::dataset::DatasetError::Read {
            path: frame.annotation.clone(),
            source,
        }
    })?;
    let ann = dataset.load_annotation(sequence, frame)?;
    Ok((ann, fingerprint))
}
