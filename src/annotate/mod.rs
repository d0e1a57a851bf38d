//! The editing core of the annotation workbench: edits, undo, autosave, the dataset lock, change
//! detection and proposals copied from the previous frame. No GUI toolkit here.
//!
//! The GUI turns input into [`Edit`]s, applies them through a frame's [`History`] (kept per frame
//! by a [`Session`]) and hands every changed annotation to the [`Autosave`] worker.

pub mod autosave;
pub mod changes;
pub mod copy;
pub mod edit;
pub mod history;
pub mod lock;

pub use autosave::{Autosave, AutosaveOptions, FlushReport, SaveEvent};
pub use changes::{ChangeState, Fingerprint, changed_files};
pub use copy::{proposals_from_previous, without_duplicates};
pub use edit::{Applied, Edit, EditError, PROPOSAL_KEY, apply, is_proposal, plant_geometry};
pub use history::{DEFAULT_UNDO_LIMIT, History, Session};
pub use lock::{DatasetLock, LOCK_FILE_NAME, LockError, LockHolder};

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
