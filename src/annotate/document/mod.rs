//! The editing service: one opened dataset with its annotations in memory, per-frame undo
//! histories, the autosave hand-off, the unsaved and conflict bookkeeping and the lock.
//!
//! Every change to an annotation goes through [`Document::apply`], [`Document::undo`],
//! [`Document::redo`] or [`Document::replace`]: each checks that the dataset is editable and the
//! frame's file loaded, records one undo step, hands the result to the autosave worker and marks
//! the frame unsaved until the worker confirms it ([`Document::poll_saves`]). No GUI toolkit
//! here: the workbench and its import dialog are thin callers, and the unit tests (`tests.rs`)
//! drive it alone. Conflicts with files changed on disk are resolved in `conflict.rs`; the
//! snapshot jobs read is in `snapshot.rs`.

mod conflict;
mod snapshot;
#[cfg(test)]
mod tests;

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::{
    Applied, Autosave, AutosaveOptions, ChangeState, DatasetLock, Edit, EditError, Fingerprint,
    FlushReport, FrameKey, LockError, SaveEvent, Session, Target, changed_files,
};
use crate::dataset::{Dataset, DatasetError, FrameAnnotation, FrameStatus};

pub use conflict::{DiskVersion, KEEP_BOTH_MERGE_PX, Resolution, union_of_plants};
pub use snapshot::Snapshot;

/// Why the service did not change an annotation, or could not open a dataset.
#[derive(Debug, thiserror::Error)]
pub enum DocumentError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("cannot start the autosave thread: {0}")]
    Autosave(String),
    /// The dataset is open read-only; the reason says why (layout, lock).
    #[error("{reason}")]
    ReadOnly { reason: String },
    /// The frame's annotation file did not load; it is not edited until it is fixed.
    #[error("the annotation of {key} did not load: {message}")]
    NotLoaded { key: FrameKey, message: String },
    #[error("there is no frame {0} in this dataset")]
    UnknownFrame(FrameKey),
    /// The edit itself was refused (unknown class, outside the image, invalid polygon, …).
    #[error(transparent)]
    Refused(#[from] EditError),
}

/// One opened dataset.
pub struct Document {
    pub dataset: Dataset,
    /// Why edits are refused (plantcentroids layout, lock held by another instance), if they are.
    pub read_only: Option<String>,
    annotations: HashMap<FrameKey, Result<FrameAnnotation, String>>,
    session: Session,
    autosave: Option<Autosave>,
    /// Held while the document lives.
    _lock: Option<DatasetLock>,
    /// Messages to show once the dataset is open (files changed on disk, lock held, …).
    notices: Vec<String>,
    /// Frames with edits the autosave worker has not confirmed yet.
    unsaved: BTreeSet<FrameKey>,
    /// Frames in conflict with a file changed on disk by another program.
    conflicts: Vec<FrameKey>,
    /// Counts every change to an annotation held ([`Self::revision`]).
    revision: u64,
}

impl Document {
    /// Opens the dataset at `root` for editing: takes the lock (read-only when another instance
    /// holds it, or for the plantcentroids layout), starts the autosave worker and reads every
    /// annotation, counting them in `loaded`. A file that does not load is kept as its error.
    pub fn open(root: &Path, loaded: &AtomicUsize) -> Result<Self, DocumentError> {
        Self::open_with_recovery(root, loaded, crate::annotate::recovery::recovery_root())
    }

    /// [`Self::open`], with the edits a failed save leaves at quit kept under `recovery` (see
    /// [`crate::annotate::recovery`]; `None`: not kept).
    pub fn open_with_recovery(
        root: &Path,
        loaded: &AtomicUsize,
        recovery: Option<PathBuf>,
    ) -> Result<Self, DocumentError> {
        let dataset = Dataset::open(root)?;
        let root = dataset.root.clone();
        let mut notices = Vec::new();
        let mut read_only = None;
        let mut lock = None;
        if dataset.is_read_only() {
            read_only = Some(
                "this plantcentroids dataset is read-only: use Save as… to convert it to \
                 stemmark's format"
                    .to_owned(),
            );
        } else {
            match DatasetLock::acquire(&root) {
                Ok(l) => {
                    if let Some(before) = l.taken_over() {
                        notices.push(format!(
                            "Took over the dataset's lock from {}, which has ended; if that \
                             stemmark is in fact still open, close it: {}",
                            before.describe(),
                            l.path().display()
                        ));
                    }
                    lock = Some(l);
                }
                Err(LockError::Held { holder, path }) => {
                    read_only = Some(format!(
                        "the dataset is open in another stemmark ({}); opened read-only: {}",
                        holder.describe(),
                        path.display()
                    ));
                }
                Err(e) => {
                    read_only = Some(format!("cannot lock the dataset, opened read-only: {e}"));
                }
            }
        }
        for kept in kept_versions(&dataset) {
            notices.push(format!(
                "A version of a frame the workbench kept when the file changed on disk while it \
                 was being edited (the frame holds the file's version): {}; open it to compare, \
                 or remove it",
                kept.display()
            ));
        }
        let recovery =
            recovery.map(|dir| crate::annotate::recovery::dataset_folder(&dir, &dataset.root));
        if let Some(folder) = &recovery {
            for kept in crate::annotate::recovery::kept_edits(folder) {
                notices.push(format!(
                    "An edit the workbench could not save when it last closed (disk full?) is kept \
                     outside the dataset (the frame holds what was saved before): {}; compare it \
                     with the frame, copy it over the frame's file, or remove it",
                    kept.display()
                ));
            }
        }
        for (sequence, target) in crate::dataset::annotations_linked_outside(&dataset) {
            notices.push(format!(
                "{sequence}: annotations/ is a link to {}, outside the dataset: edits of its \
                 frames are written there",
                target.display()
            ));
        }
        let files: Vec<PathBuf> = dataset
            .sequences
            .iter()
            .flat_map(|s| s.frames.iter().map(|f| f.annotation.clone()))
            .collect();
        let mut autosave = None;
        if read_only.is_none() {
            // Holding the lock, no other stemmark writes here: what a killed write left goes.
            for path in remove_leftover_temporaries(&dataset) {
                tracing::info!(
                    "removed a temporary file a killed write left: {}",
                    path.display()
                );
            }
            let changed = changed_files(&root, &files);
            if !changed.is_empty() {
                notices.push(changed_notice(&root, &changed));
            }
            let baseline = ChangeState::baseline(&root, &files);
            autosave = Some(
                Autosave::spawn(
                    Target::for_dataset(&dataset),
                    Some(baseline),
                    AutosaveOptions {
                        recovery,
                        ..AutosaveOptions::default()
                    },
                )
                .map_err(|e| DocumentError::Autosave(e.to_string()))?,
            );
        }
        let mut annotations = HashMap::new();
        for sequence in &dataset.sequences {
            for frame in &sequence.frames {
                let key = FrameKey::new(sequence.id(), &frame.name);
                let fingerprint = Fingerprint::of_file(&frame.annotation).ok().flatten();
                let ann = dataset
                    .load_annotation(sequence, frame)
                    .map_err(|e| e.to_string());
                if let Some(autosave) = &autosave {
                    autosave.loaded(&key, fingerprint);
                }
                annotations.insert(key, ann);
                loaded.fetch_add(1, Ordering::Relaxed);
            }
        }
        Ok(Self {
            dataset,
            read_only,
            annotations,
            session: Session::default(),
            autosave,
            _lock: lock,
            notices,
            unsaved: BTreeSet::new(),
            conflicts: Vec::new(),
            revision: 0,
        })
    }

    // ---- Queries ----

    pub fn name(&self) -> &str {
        &self.dataset.meta.name
    }

    pub fn key(&self, seq: usize, frame: usize) -> Option<FrameKey> {
        let sequence = self.dataset.sequences.get(seq)?;
        let f = sequence.frames.get(frame)?;
        Some(FrameKey::new(sequence.id(), &f.name))
    }

    /// A frame's annotation, or the message of why its file did not load; `None` for a frame
    /// that is not in the dataset.
    pub fn annotation(&self, key: &FrameKey) -> Option<Result<&FrameAnnotation, &str>> {
        self.annotations
            .get(key)
            .map(|a| a.as_ref().map_err(String::as_str))
    }

    /// A frame's annotation when it loaded.
    pub fn loaded_annotation(&self, key: &FrameKey) -> Option<&FrameAnnotation> {
        self.annotations.get(key)?.as_ref().ok()
    }

    pub fn status(&self, key: &FrameKey) -> Option<FrameStatus> {
        self.loaded_annotation(key).map(|a| a.status)
    }

    /// Messages for the user about the opening (files changed on disk, …).
    pub fn notices(&self) -> &[String] {
        &self.notices
    }

    /// Frames with edits not yet confirmed on disk.
    pub fn unsaved(&self) -> &BTreeSet<FrameKey> {
        &self.unsaved
    }

    /// Whether every edit is confirmed on disk.
    pub fn all_saved(&self) -> bool {
        self.unsaved.is_empty()
    }

    /// Frames whose file another program changed while this session had edits for it.
    pub fn conflicts(&self) -> &[FrameKey] {
        &self.conflicts
    }

    /// Undo and redo steps held for a frame.
    pub fn undo_redo_steps(&self, key: &FrameKey) -> (usize, usize) {
        self.session
            .get(key)
            .map_or((0, 0), |h| (h.undo_steps(), h.redo_steps()))
    }

    /// Frames done (or reviewed) and total of sequence `seq`.
    pub fn progress(&self, seq: usize) -> (usize, usize) {
        let Some(sequence) = self.dataset.sequences.get(seq) else {
            return (0, 0);
        };
        let done = sequence
            .frames
            .iter()
            .filter(|f| {
                matches!(
                    self.status(&FrameKey::new(sequence.id(), &f.name)),
                    Some(FrameStatus::Done | FrameStatus::Reviewed)
                )
            })
            .count();
        (done, sequence.frames.len())
    }

    /// The first frame (sequence, frame) that is not done or reviewed; else the first frame.
    pub fn first_unfinished(&self) -> (usize, usize) {
        self.next_unfinished_after(None).unwrap_or((0, 0))
    }

    /// The next frame after `after` (from the start when `None`) that is not done, in dataset
    /// order.
    pub fn next_unfinished_after(&self, after: Option<(usize, usize)>) -> Option<(usize, usize)> {
        let all: Vec<(usize, usize)> = self
            .dataset
            .sequences
            .iter()
            .enumerate()
            .flat_map(|(s, seq)| (0..seq.frames.len()).map(move |f| (s, f)))
            .collect();
        let start = after
            .and_then(|a| all.iter().position(|&x| x == a).map(|i| i + 1))
            .unwrap_or(0);
        all.iter()
            .skip(start)
            .chain(all.iter().take(start))
            .copied()
            .find(|&(s, f)| {
                self.key(s, f).is_some_and(|k| {
                    !matches!(
                        self.status(&k),
                        Some(FrameStatus::Done | FrameStatus::Reviewed)
                    )
                })
            })
    }

    /// The annotation file of a frame.
    pub fn annotation_path(&self, key: &FrameKey) -> Option<PathBuf> {
        self.dataset
            .sequence(&key.sequence)?
            .frame(&key.frame)
            .map(|f| f.annotation.clone())
    }

    // ---- Edits ----

    /// Whether the frame can be edited now: the dataset is not read-only and its file loaded.
    pub fn check_editable(&self, key: &FrameKey) -> Result<(), DocumentError> {
        if let Some(reason) = &self.read_only {
            return Err(DocumentError::ReadOnly {
                reason: reason.clone(),
            });
        }
        match self.annotations.get(key) {
            Some(Ok(_)) => Ok(()),
            Some(Err(message)) => Err(DocumentError::NotLoaded {
                key: key.clone(),
                message: message.clone(),
            }),
            None => Err(DocumentError::UnknownFrame(key.clone())),
        }
    }

    /// The annotation to change, after [`Self::check_editable`].
    fn editable(&mut self, key: &FrameKey) -> Result<&mut FrameAnnotation, DocumentError> {
        self.check_editable(key)?;
        match self.annotations.get_mut(key) {
            Some(Ok(ann)) => Ok(ann),
            _ => Err(DocumentError::UnknownFrame(key.clone())),
        }
    }

    /// Hands a changed frame to the autosave worker and marks it unsaved.
    fn changed(&mut self, key: &FrameKey) {
        self.revision += 1;
        if let (Some(autosave), Some(Ok(ann))) = (&self.autosave, self.annotations.get(key)) {
            autosave.save(key, ann);
        }
        self.unsaved.insert(key.clone());
    }

    /// Applies `edit` to a frame: one undo step (or part of the interaction in progress) when it
    /// changes anything, then autosave. A refused edit changes nothing.
    pub fn apply(&mut self, key: &FrameKey, edit: &Edit) -> Result<Applied, DocumentError> {
        self.check_editable(key)?;
        let Self {
            annotations,
            session,
            dataset,
            ..
        } = self;
        let Some(Ok(ann)) = annotations.get_mut(key) else {
            return Err(DocumentError::UnknownFrame(key.clone()));
        };
        let applied = session.history(key).apply(ann, &dataset.meta, edit)?;
        if applied.changed {
            self.changed(key);
        }
        Ok(applied)
    }

    /// Undoes the last step of a frame; `Ok(false)` when there is none.
    pub fn undo(&mut self, key: &FrameKey) -> Result<bool, DocumentError> {
        self.undo_redo(key, false)
    }

    /// Redoes the last undone step of a frame; `Ok(false)` when there is none.
    pub fn redo(&mut self, key: &FrameKey) -> Result<bool, DocumentError> {
        self.undo_redo(key, true)
    }

    fn undo_redo(&mut self, key: &FrameKey, redo: bool) -> Result<bool, DocumentError> {
        self.check_editable(key)?;
        let Some(Ok(ann)) = self.annotations.get_mut(key) else {
            return Err(DocumentError::UnknownFrame(key.clone()));
        };
        let history = self.session.history(key);
        let done = if redo {
            history.redo_in_place(ann)
        } else {
            history.undo_in_place(ann)
        };
        if done {
            self.changed(key);
        }
        Ok(done)
    }

    /// Replaces a frame's whole annotation (an import) as one undo step; `Ok(false)` when it is
    /// the same as the one held. A frame whose file did not load is refused.
    pub fn replace(
        &mut self,
        key: &FrameKey,
        annotation: FrameAnnotation,
    ) -> Result<bool, DocumentError> {
        let ann = self.editable(key)?;
        if *ann == annotation {
            return Ok(false);
        }
        let before = std::mem::replace(ann, annotation);
        self.session.history(key).record(before);
        self.changed(key);
        Ok(true)
    }

    /// Starts an interaction on a frame (a drag, typing a note): the edits until
    /// [`Self::end_interaction`] become one undo step.
    pub fn begin_interaction(&mut self, key: &FrameKey) {
        if let Some(Ok(ann)) = self.annotations.get(key) {
            self.session.history(key).begin_interaction(ann);
        }
    }

    /// Ends the interaction on a frame (nothing when none is in progress).
    pub fn end_interaction(&mut self, key: &FrameKey) {
        if let Some(Ok(ann)) = self.annotations.get(key) {
            self.session.history(key).end_interaction(ann);
        }
    }

    // ---- Autosave ----

    /// What the autosave worker reported since the last call; confirmed frames are no longer
    /// unsaved, conflicting ones are listed in [`Self::conflicts`].
    pub fn poll_saves(&mut self) -> Vec<SaveEvent> {
        let events = self
            .autosave
            .as_ref()
            .map(Autosave::poll)
            .unwrap_or_default();
        for event in &events {
            match event {
                SaveEvent::Saved { key, .. } => {
                    self.unsaved.remove(key);
                }
                SaveEvent::Conflict { key, .. } => {
                    if !self.conflicts.contains(key) {
                        self.conflicts.push(key.clone());
                    }
                }
                SaveEvent::Failed { .. } => {}
            }
        }
        events
    }

    /// A number that grows with every change to the annotations held (an edit, undo, redo,
    /// replace or reload): what is computed from them is current while it stays the same.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// The frames the document holds.
    pub fn frame_keys(&self) -> BTreeSet<FrameKey> {
        self.annotations.keys().cloned().collect()
    }

    /// Takes in the sequences and frames that appeared since the dataset was opened (the demo's
    /// frames generated in the background, a sequence added), as [`Rescan::read`] found them in
    /// a job: the dataset as it is now on disk, and the frames the document did not hold. The
    /// frames held already stay as they are, edits and histories included. Returns how many
    /// frames were added.
    pub fn take_rescan(&mut self, rescan: Rescan) -> usize {
        let mut added = 0;
        for (key, fingerprint, ann) in rescan.frames {
            if self.annotations.contains_key(&key) {
                continue;
            }
            if let Some(autosave) = &self.autosave {
                autosave.loaded(&key, fingerprint);
            }
            self.annotations.insert(key, ann);
            added += 1;
        }
        self.dataset = rescan.dataset;
        added
    }

    /// Checks whether the file of `key` was changed on disk by another program since this session
    /// loaded or wrote it (the autosave worker reads it in the background); a change shows up as
    /// a conflict in [`Self::poll_saves`], to keep, reload or merge.
    pub fn check_on_disk(&self, key: &FrameKey) {
        if let Some(autosave) = &self.autosave {
            autosave.check(key);
        }
    }

    /// Waits until every edit handed over is written (or failed); `None` when read-only.
    pub fn flush(&self) -> Option<FlushReport> {
        self.autosave.as_ref().map(Autosave::flush)
    }
}

/// A dataset's folder read again, with the frames a document did not hold
/// ([`Document::take_rescan`]).
pub struct Rescan {
    dataset: Dataset,
    frames: Vec<(
        FrameKey,
        Option<Fingerprint>,
        Result<FrameAnnotation, String>,
    )>,
}

impl Rescan {
    /// Opens the dataset at `root` and loads the annotations of the frames not in `known`: file
    /// work, for a job.
    pub fn read(root: &Path, known: &BTreeSet<FrameKey>) -> Result<Self, DocumentError> {
        let dataset = Dataset::open(root)?;
        let mut frames = Vec::new();
        for sequence in &dataset.sequences {
            for frame in &sequence.frames {
                let key = FrameKey::new(sequence.id(), &frame.name);
                if known.contains(&key) {
                    continue;
                }
                let fingerprint = Fingerprint::of_file(&frame.annotation).ok().flatten();
                let ann = dataset
                    .load_annotation(sequence, frame)
                    .map_err(|e| e.to_string());
                frames.push((key, fingerprint, ann));
            }
        }
        Ok(Self { dataset, frames })
    }

    /// The dataset's root, as read.
    pub fn root(&self) -> &Path {
        &self.dataset.root
    }
}

/// The versions of frames the autosave kept beside their files when a quit found them in
/// conflict with a change on disk (`.<frame>.kept-<secs>.json` in the annotation folders).
pub fn kept_versions(dataset: &Dataset) -> Vec<PathBuf> {
    use crate::annotate::autosave::{KEPT_INFIX, KEPT_PREFIX};
    let mut kept = files_named(annotation_folders(dataset), |name| {
        name.starts_with(KEPT_PREFIX) && name.contains(KEPT_INFIX) && name.ends_with(".json")
    });
    kept.sort();
    kept
}

/// The folders that hold the dataset's annotation files.
fn annotation_folders(dataset: &Dataset) -> BTreeSet<PathBuf> {
    dataset
        .sequences
        .iter()
        .flat_map(|s| s.frames.iter().filter_map(|f| f.annotation.parent()))
        .map(Path::to_path_buf)
        .collect()
}

/// The files directly in `folders` whose name passes `keep` (folders that cannot be listed are
/// left out).
fn files_named(
    folders: impl IntoIterator<Item = PathBuf>,
    keep: impl Fn(&str) -> bool,
) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for folder in folders {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.filter_map(Result::ok) {
            if keep(&entry.file_name().to_string_lossy()) {
                files.push(entry.path());
            }
        }
    }
    files
}

/// Removes the temporary files (`.stemmark-*.tmp`) that writes killed half-way left in the
/// dataset's folder and its annotation folders; returns those removed. Call it only while
/// holding the dataset's lock.
pub fn remove_leftover_temporaries(dataset: &Dataset) -> Vec<PathBuf> {
    let folders = std::iter::once(dataset.root.clone()).chain(annotation_folders(dataset));
    files_named(folders, |name| {
        name.starts_with(".stemmark-") && name.ends_with(".tmp")
    })
    .into_iter()
    .filter(|path| path.is_file() && std::fs::remove_file(path).is_ok())
    .collect()
}

/// The notice for annotation files changed since stemmark last saw the dataset.
fn changed_notice(root: &Path, changed: &[PathBuf]) -> String {
    let shown: Vec<String> = changed
        .iter()
        .take(5)
        .map(|p| p.strip_prefix(root).unwrap_or(p).display().to_string())
        .collect();
    format!(
        "{} annotation file{} changed on disk since stemmark last saw this dataset (another \
         program or a copy): {}{}. They are shown as they are now.",
        changed.len(),
        if changed.len() == 1 { "" } else { "s" },
        shown.join(", "),
        if changed.len() > 5 { ", …" } else { "" }
    )
}
