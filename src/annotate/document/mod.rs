//! The editing service: one opened dataset with its annotations in memory, per-frame undo
//! histories, the autosave hand-off, the unsaved and conflict bookkeeping and the lock.
//!
//! Every change to an annotation goes through [`Document::apply`], [`Document::undo`],
//! [`Document::redo`] or [`Document::replace`]: each checks that the dataset is editable and the
//! frame's file loaded, records one undo step, hands the result to the autosave worker and marks
//! the frame unsaved until the worker confirms it ([`Document::poll_saves`]). No GUI toolkit
//! here: the workbench and its import dialog are thin callers, and the unit tests below drive it
//! alone.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::{
    Applied, Autosave, AutosaveOptions, ChangeState, DatasetLock, Edit, EditError, Fingerprint,
    FlushReport, FrameKey, LockError, SaveEvent, Session, Target, changed_files,
};
use crate::dataset::{Dataset, DatasetError, Frame, FrameAnnotation, FrameStatus, Sequence};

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
                    AutosaveOptions::default(),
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

    /// A copy of the dataset and of every annotation as held, for work on another thread
    /// (Save as…, exports) that must write what the user sees.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            dataset: self.dataset.clone(),
            annotations: self.annotations.clone(),
        }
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

    /// A number that grows with every change to the annotations held (an edit, undo, redo,
    /// replace or reload): what is computed from them is current while it stays the same.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// Reads the dataset's folder again and takes in the sequences and frames that appeared since
    /// it was opened (the demo's frames generated in the background); the frames held already
    /// stay as they are, edits and histories included. Returns how many frames were added.
    pub fn rescan(&mut self) -> Result<usize, DocumentError> {
        let dataset = Dataset::open(&self.dataset.root)?;
        let mut added = 0;
        for sequence in &dataset.sequences {
            for frame in &sequence.frames {
                let key = FrameKey::new(sequence.id(), &frame.name);
                if self.annotations.contains_key(&key) {
                    continue;
                }
                let fingerprint = Fingerprint::of_file(&frame.annotation).ok().flatten();
                let ann = dataset
                    .load_annotation(sequence, frame)
                    .map_err(|e| e.to_string());
                if let Some(autosave) = &self.autosave {
                    autosave.loaded(&key, fingerprint);
                }
                self.annotations.insert(key, ann);
                added += 1;
            }
        }
        self.dataset = dataset;
        Ok(added)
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

/// Removes the temporary files (`.stemmark-*.tmp`) that writes killed half-way left in the
/// dataset's folder and its annotation folders; returns those removed. Call it only while
/// holding the dataset's lock.
pub fn remove_leftover_temporaries(dataset: &Dataset) -> Vec<PathBuf> {
    let folders = std::iter::once(dataset.root.clone()).chain(
        dataset
            .sequences
            .iter()
            .flat_map(|s| s.frames.iter().filter_map(|f| f.annotation.parent()))
            .map(Path::to_path_buf)
            .collect::<BTreeSet<_>>(),
    );
    let mut removed = Vec::new();
    for folder in folders {
        let Ok(entries) = std::fs::read_dir(&folder) else {
            continue;
        };
        for entry in entries.filter_map(Result::ok) {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            let path = entry.path();
            if name.starts_with(".stemmark-")
                && name.ends_with(".tmp")
                && path.is_file()
                && std::fs::remove_file(&path).is_ok()
            {
                removed.push(path);
            }
        }
    }
    removed
}

/// The dataset and its annotations as they were held at one moment ([`Document::snapshot`]).
#[derive(Clone)]
pub struct Snapshot {
    pub dataset: Dataset,
    annotations: HashMap<FrameKey, Result<FrameAnnotation, String>>,
}

impl Snapshot {
    /// A frame's annotation as it was held, or why its file did not load.
    pub fn annotation(&self, key: &FrameKey) -> Option<Result<&FrameAnnotation, &str>> {
        self.annotations
            .get(key)
            .map(|a| a.as_ref().map_err(String::as_str))
    }

    /// A frame's annotation as it was held (read from its file when it was not), or why there is
    /// none.
    pub fn held_annotation(
        &self,
        seq: &Sequence,
        frame: &Frame,
    ) -> Result<FrameAnnotation, String> {
        held(&self.dataset, &self.annotations, seq, frame)
    }
}

/// A frame's annotation from `annotations`, else from its file.
fn held(
    dataset: &Dataset,
    annotations: &HashMap<FrameKey, Result<FrameAnnotation, String>>,
    seq: &Sequence,
    frame: &Frame,
) -> Result<FrameAnnotation, String> {
    match annotations.get(&FrameKey::new(seq.id(), &frame.name)) {
        Some(Ok(ann)) => Ok(ann.clone()),
        Some(Err(e)) => Err(format!(
            "the annotation of {}/{} did not load: {e}",
            seq.id(),
            frame.name
        )),
        None => dataset
            .load_annotation(seq, frame)
            .map_err(|e| e.to_string()),
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Plant;
    use crate::geometry::Point;
    use crate::synthetic::{SynthConfig, generate_dataset};

    /// A small generated dataset of one sequence of two frames.
    fn dataset(dir: &Path) -> PathBuf {
        let root = dir.join("data");
        let config = SynthConfig {
            seed: 5,
            frames: 2,
            sequences: vec!["A-W4".into()],
            width: 320,
            height: 240,
            fields: Default::default(),
            ..SynthConfig::default()
        };
        generate_dataset(&config, &root, &|_, _| {}).unwrap();
        root
    }

    fn open(root: &Path) -> Document {
        Document::open(root, &AtomicUsize::new(0)).unwrap()
    }

    fn add_point(doc: &mut Document, key: &FrameKey, x: f64) -> Result<Applied, DocumentError> {
        doc.apply(
            key,
            &Edit::AddPoint {
                class: "sugar_beet".into(),
                sep: Point::new(x, 10.0),
            },
        )
    }

    fn wait_saved(doc: &mut Document) {
        for _ in 0..400 {
            doc.poll_saves();
            if doc.all_saved() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        panic!("edits not saved: {:?}", doc.unsaved());
    }

    #[test]
    fn temporary_files_a_kill_left_are_removed_at_the_next_open() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let annotations = root.join("sequences/A-W4/annotations");
        let left = annotations.join(".stemmark-AbC123.tmp");
        std::fs::write(&left, b"{\"schema_version\": 1, \"ima").unwrap();
        let kept = annotations.join("notes.tmp");
        std::fs::write(&kept, b"someone else's").unwrap();
        let doc = open(&root);
        assert!(!left.exists());
        assert!(kept.exists(), "only stemmark's own temporary files go");
        drop(doc);
        // A read-only opening (another instance holds the lock) removes nothing.
        let _holder = DatasetLock::acquire(&root).unwrap();
        std::fs::write(&left, b"half").unwrap();
        let doc = open(&root);
        assert!(doc.read_only.is_some());
        assert!(left.exists());
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_stale_lock_taken_over_is_a_notice_for_the_user() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let gone = super::super::LockHolder {
            // Above the kernel's pid limit: a process that cannot be running.
            pid: 4_194_304 + 17,
            ..super::super::LockHolder::this_process()
        };
        std::fs::write(
            root.join(super::super::LOCK_FILE_NAME),
            serde_json::to_vec(&gone).unwrap(),
        )
        .unwrap();
        let doc = open(&root);
        assert!(doc.read_only.is_none());
        assert!(
            doc.notices()
                .iter()
                .any(|n| n.starts_with("Took over the dataset's lock from process 4194321")),
            "{:?}",
            doc.notices()
        );
    }

    fn plants(doc: &Document, key: &FrameKey) -> Vec<Plant> {
        doc.loaded_annotation(key).unwrap().plants.clone()
    }

    #[test]
    fn an_edit_is_one_undo_step_and_reaches_the_disk() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let mut doc = open(&root);
        let key = doc.key(0, 0).unwrap();
        let before = plants(&doc, &key).len();
        let applied = add_point(&mut doc, &key, 20.0).unwrap();
        assert!(applied.changed);
        assert!(doc.unsaved().contains(&key));
        assert_eq!(doc.undo_redo_steps(&key), (1, 0));
        wait_saved(&mut doc);
        let reopened = Dataset::open(&root).unwrap();
        let seq = &reopened.sequences[0];
        let on_disk = reopened.load_annotation(seq, &seq.frames[0]).unwrap();
        assert_eq!(on_disk.plants.len(), before + 1);

        assert!(doc.undo(&key).unwrap());
        assert_eq!(plants(&doc, &key).len(), before);
        assert!(doc.redo(&key).unwrap());
        assert_eq!(plants(&doc, &key).len(), before + 1);
        assert!(!doc.redo(&key).unwrap(), "nothing left to redo");
        wait_saved(&mut doc);
    }

    #[test]
    fn a_refused_edit_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let mut doc = open(&root);
        let key = doc.key(0, 0).unwrap();
        let before = plants(&doc, &key);
        let err = add_point(&mut doc, &key, -5.0).unwrap_err();
        assert!(matches!(err, DocumentError::Refused(_)), "{err}");
        assert_eq!(plants(&doc, &key), before);
        assert!(doc.all_saved());
        assert_eq!(doc.undo_redo_steps(&key), (0, 0));
        let unknown = FrameKey::new("A-W4", "no-such-frame");
        assert!(matches!(
            add_point(&mut doc, &unknown, 5.0),
            Err(DocumentError::UnknownFrame(_))
        ));
    }

    #[test]
    fn an_interaction_is_one_undo_step() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let mut doc = open(&root);
        let key = doc.key(0, 0).unwrap();
        let id = add_point(&mut doc, &key, 20.0)
            .unwrap()
            .new_plant_id()
            .unwrap();
        doc.begin_interaction(&key);
        for note in ["a", "ab", "abc"] {
            doc.apply(
                &key,
                &Edit::SetNote {
                    plant_id: id,
                    note: Some(note.into()),
                },
            )
            .unwrap();
        }
        doc.end_interaction(&key);
        assert_eq!(doc.undo_redo_steps(&key), (2, 0));
        assert!(doc.undo(&key).unwrap());
        let plant = plants(&doc, &key).into_iter().find(|p| p.id == id).unwrap();
        assert_eq!(plant.note, None, "one undo takes the whole note back");
    }

    #[test]
    fn replace_is_one_step_and_skips_an_equal_annotation() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let mut doc = open(&root);
        let key = doc.key(0, 1).unwrap();
        let held = doc.loaded_annotation(&key).unwrap().clone();
        assert!(!doc.replace(&key, held.clone()).unwrap());
        let empty = FrameAnnotation::new(held.image);
        assert!(doc.replace(&key, empty).unwrap());
        assert!(plants(&doc, &key).is_empty());
        assert!(doc.undo(&key).unwrap());
        assert_eq!(plants(&doc, &key), held.plants);
        wait_saved(&mut doc);
    }

    #[test]
    fn a_second_document_is_read_only_and_refuses_every_change() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let _first = open(&root);
        let mut second = open(&root);
        let reason = second.read_only.clone().unwrap();
        assert!(reason.contains("another stemmark"), "{reason}");
        let key = second.key(0, 0).unwrap();
        let held = second.loaded_annotation(&key).unwrap().clone();
        for result in [
            add_point(&mut second, &key, 20.0).map(|_| ()),
            second.undo(&key).map(|_| ()),
            second
                .replace(&key, FrameAnnotation::new(held.image))
                .map(|_| ()),
        ] {
            assert!(matches!(result, Err(DocumentError::ReadOnly { .. })));
        }
        assert_eq!(second.loaded_annotation(&key), Some(&held));
        assert!(second.flush().is_none(), "no autosave when read-only");
    }

    #[test]
    fn a_frame_whose_file_did_not_load_is_not_edited() {
        let dir = tempfile::tempdir().unwrap();
        let root = dataset(dir.path());
        let path = {
            let doc = open(&root);
            doc.annotation_path(&doc.key(0, 0).unwrap()).unwrap()
        };
        std::fs::write(&path, b"{ truncated").unwrap();
        let mut doc = open(&root);
        let key = doc.key(0, 0).unwrap();
        assert!(doc.annotation(&key).unwrap().is_err());
        let err = add_point(&mut doc, &key, 20.0).unwrap_err();
        assert!(matches!(err, DocumentError::NotLoaded { .. }), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), b"{ truncated");
    }
}
