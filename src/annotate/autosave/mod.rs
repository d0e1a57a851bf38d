//! The autosave worker: a named background thread that writes edited annotations atomically,
//! within a second of the edit, and never over a file that another program changed.
//!
//! The UI hands every changed annotation to [`Autosave::save`] (cheap: a channel send) and polls
//! [`Autosave::poll`] for [`SaveEvent`]s. Contract:
//! - **Debounce**: saves of one frame are coalesced; a frame is written [`AutosaveOptions::quiet`]
//!   (250 ms) after the first unsaved edit, and at most once per `quiet`, so an edit reaches
//!   disk within about `quiet` plus the write (well under 1 s), and a drag writes four times a
//!   second, not sixty.
//! - **Atomic**: each write goes to a temporary file in the same folder, is flushed and renamed
//!   over the old file (`crate::dataset::io::write_atomic`); a kill leaves the old or the new file,
//!   never a truncated one (temporary files are dot-files, which loaders skip).
//! - **Failures** are reported (the message names the file), the annotation is kept and the write
//!   retried every [`AutosaveOptions::retry_after`]; nothing handed over is dropped.
//! - **Conflicts**: before overwriting, the file's content is compared with what this session
//!   loaded or last wrote ([`Autosave::loaded`]; otherwise the state recorded at the start of the
//!   session, otherwise what is on disk at the first write). If another program changed it, the
//!   worker reports [`SaveEvent::Conflict`] and keeps the user's version until the UI calls
//!   [`Autosave::overwrite`] or [`Autosave::discard`] (then reloads).
//! - [`Autosave::flush`] blocks until everything handed over is written (or failed, or is in
//!   conflict); dropping the worker flushes too.

mod worker;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::dataset::{Dataset, DatasetMeta, FrameAnnotation};

use super::FrameKey;
use super::changes::{ChangeState, Fingerprint, annotation_files};
use worker::Worker;
pub use worker::{KEPT_INFIX, KEPT_PREFIX};

/// Name of the worker thread.
pub const THREAD_NAME: &str = "stemmark-autosave";

/// Timing of the worker.
#[derive(Clone, Debug)]
pub struct AutosaveOptions {
    /// Delay after the first unsaved edit of a frame, and least time between two writes of it.
    pub quiet: Duration,
    /// Delay before a failed write is tried again.
    pub retry_after: Duration,
    /// Where a flush keeps the edits it could not write (a
    /// [`super::recovery::dataset_folder`], outside the dataset); `None`: nowhere.
    pub recovery: Option<PathBuf>,
}

impl Default for AutosaveOptions {
    fn default() -> Self {
        Self {
            quiet: Duration::from_millis(250),
            retry_after: Duration::from_secs(1),
            recovery: None,
        }
    }
}

/// What the worker reports to the UI.
#[derive(Clone, Debug, PartialEq)]
pub enum SaveEvent {
    /// The frame's annotation is on disk.
    Saved { key: FrameKey, path: PathBuf },
    /// A write failed; the annotation is kept and the write retried.
    Failed {
        key: FrameKey,
        path: PathBuf,
        message: String,
        /// What kind of failure, for a short word in the status bar.
        problem: SaveProblem,
    },
    /// The file was changed on disk by another program since this session loaded or wrote it;
    /// the user's version is kept in memory, unsaved, until [`Autosave::overwrite`] or
    /// [`Autosave::discard`].
    Conflict { key: FrameKey, path: PathBuf },
}

/// Why a write failed, in the words of a status bar.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SaveProblem {
    /// No space left on the device (or over quota).
    DiskFull,
    /// The annotation file is read-only: it is not replaced.
    ReadOnly,
    /// Anything else (the message says what).
    Other,
}

impl SaveProblem {
    fn of_io(e: &std::io::Error) -> Self {
        // ENOSPC and EDQUOT on Linux.
        if e.kind() == std::io::ErrorKind::StorageFull
            || e.kind() == std::io::ErrorKind::QuotaExceeded
            || matches!(e.raw_os_error(), Some(28 | 122))
        {
            Self::DiskFull
        } else {
            Self::Other
        }
    }
}

impl std::fmt::Display for SaveProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::DiskFull => "disk full",
            Self::ReadOnly => "read-only file",
            Self::Other => "write failed",
        })
    }
}

impl SaveEvent {
    pub fn key(&self) -> &FrameKey {
        match self {
            Self::Saved { key, .. } | Self::Failed { key, .. } | Self::Conflict { key, .. } => key,
        }
    }
}

impl std::fmt::Display for SaveEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Saved { key, path } => write!(f, "saved frame {key}: {}", path.display()),
            Self::Failed {
                key, path, message, ..
            } => write!(
                f,
                "cannot save frame {key} (kept in memory, retrying): {message}: {}",
                path.display()
            ),
            Self::Conflict { key, path } => write!(
                f,
                "frame {key} was changed on disk by another program; your version is kept in \
                 memory: overwrite the file or reload it: {}",
                path.display()
            ),
        }
    }
}

/// What a flush left unsaved.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlushReport {
    /// Frames whose write failed (still retried).
    pub failed: Vec<FrameKey>,
    /// Frames in conflict with a file changed on disk.
    pub conflicts: Vec<FrameKey>,
    /// Where the workbench's version of each frame in conflict was kept, beside the file that
    /// changed on disk (neither version is lost; the next opening says so).
    pub kept: Vec<(FrameKey, PathBuf)>,
    /// Where each frame whose write failed was kept outside the dataset
    /// ([`AutosaveOptions::recovery`]); the next opening lists them.
    pub recovered: Vec<(FrameKey, PathBuf)>,
}

impl FlushReport {
    pub fn all_saved(&self) -> bool {
        self.failed.is_empty() && self.conflicts.is_empty()
    }
}

enum Command {
    Save(FrameKey, Box<FrameAnnotation>),
    Loaded(FrameKey, Option<Fingerprint>),
    Overwrite(FrameKey),
    Discard(FrameKey),
    Check(FrameKey),
    Flush(Sender<FlushReport>),
}

/// Maps a frame to its annotation file.
pub type PathOf = Box<dyn Fn(&FrameKey) -> PathBuf + Send>;

/// Where and how the worker writes.
pub struct Target {
    /// The dataset's root folder (for the change state).
    pub root: PathBuf,
    /// With it, every annotation is checked as the dataset's loader checks a file (classes,
    /// geometry, polygons, SEPs inside the image, schema) before it is written; an invalid one is
    /// reported as a failed save and never written.
    pub meta: Option<DatasetMeta>,
    pub path_of: PathOf,
}

impl Target {
    /// The annotation files of a native dataset: `Frame::annotation` of each listed frame, and
    /// `<sequence>/annotations/<frame>.json` for a frame not listed.
    pub fn for_dataset(dataset: &Dataset) -> Self {
        let mut paths: HashMap<FrameKey, PathBuf> = HashMap::new();
        let mut sequence_dirs: HashMap<String, PathBuf> = HashMap::new();
        for sequence in &dataset.sequences {
            sequence_dirs.insert(sequence.id().to_owned(), sequence.dir.clone());
            for frame in &sequence.frames {
                paths.insert(
                    FrameKey::new(sequence.id(), &frame.name),
                    frame.annotation.clone(),
                );
            }
        }
        let sequences_dir = dataset.root.join("sequences");
        let path_of = move |key: &FrameKey| -> PathBuf {
            if let Some(path) = paths.get(key) {
                return path.clone();
            }
            let dir = sequence_dirs
                .get(&key.sequence)
                .cloned()
                .unwrap_or_else(|| sequences_dir.join(&key.sequence));
            dir.join("annotations").join(format!("{}.json", key.frame))
        };
        Self {
            root: dataset.root.clone(),
            meta: Some(dataset.meta.clone()),
            path_of: Box::new(path_of),
        }
    }
}

/// Why autosave could not start.
#[derive(Debug, thiserror::Error)]
pub enum AutosaveError {
    #[error("this dataset layout is read-only (save it as a stemmark dataset to edit it): {}", root.display())]
    ReadOnly { root: PathBuf },
    #[error("cannot start the autosave thread: {0}")]
    Spawn(#[from] std::io::Error),
}

/// Handle of the autosave worker. Dropping it writes what is pending and stops the thread.
pub struct Autosave {
    commands: Option<Sender<Command>>,
    events: Receiver<SaveEvent>,
    worker: Option<JoinHandle<()>>,
}

impl Autosave {
    /// Starts the worker for an opened native dataset (hold its [`super::DatasetLock`] first),
    /// recording this session's baseline of its annotation files (see [`super::changes`]: call
    /// [`super::changed_since_last_session`] before, to tell the user what changed).
    pub fn for_dataset(dataset: &Dataset, options: AutosaveOptions) -> Result<Self, AutosaveError> {
        if dataset.is_read_only() {
            return Err(AutosaveError::ReadOnly {
                root: dataset.root.clone(),
            });
        }
        let baseline = ChangeState::baseline(&dataset.root, &annotation_files(dataset));
        Ok(Self::spawn(
            Target::for_dataset(dataset),
            Some(baseline),
            options,
        )?)
    }

    /// Starts the worker. With a `change_state` (the baseline of this session, see
    /// [`super::changes`]) the worker writes it at once and keeps it up to date with every file
    /// it writes.
    pub fn spawn(
        target: Target,
        change_state: Option<ChangeState>,
        options: AutosaveOptions,
    ) -> std::io::Result<Self> {
        let (commands, command_rx) = mpsc::channel();
        let (event_tx, events) = mpsc::channel();
        let mut worker = Worker::new(target, change_state, options, event_tx);
        let worker = std::thread::Builder::new()
            .name(THREAD_NAME.to_owned())
            .spawn(move || worker.run(&command_rx))?;
        Ok(Self {
            commands: Some(commands),
            events,
            worker: Some(worker),
        })
    }

    /// Hands over the current annotation of a frame to be written.
    pub fn save(&self, key: &FrameKey, ann: &FrameAnnotation) {
        self.send(Command::Save(key.clone(), Box::new(ann.clone())));
    }

    /// Tells the worker what the frame's file held when the UI loaded it (`None`: no file), the
    /// baseline of the conflict check. Drops any unsaved version of the frame: call it after
    /// loading or reloading a frame, before its first edit.
    pub fn loaded(&self, key: &FrameKey, fingerprint: Option<Fingerprint>) {
        self.send(Command::Loaded(key.clone(), fingerprint));
    }

    /// Resolves a conflict by writing the user's version over the changed file.
    pub fn overwrite(&self, key: &FrameKey) {
        self.send(Command::Overwrite(key.clone()));
    }

    /// Resolves a conflict by dropping the user's unsaved version (the UI then reloads the
    /// frame and calls [`Autosave::loaded`]).
    /// Compares the file of `key` with what this session loaded or last wrote; a file another
    /// program changed meanwhile is reported as [`SaveEvent::Conflict`] (and not written over).
    pub fn check(&self, key: &FrameKey) {
        self.send(Command::Check(key.clone()));
    }

    pub fn discard(&self, key: &FrameKey) {
        self.send(Command::Discard(key.clone()));
    }

    /// Events since the last poll, oldest first. Never blocks.
    pub fn poll(&self) -> Vec<SaveEvent> {
        self.events.try_iter().collect()
    }

    /// Writes everything pending now, ignoring the debounce, and waits until done. Frames in
    /// conflict are not written; failed writes are retried later as usual.
    pub fn flush(&self) -> FlushReport {
        let (reply, answer) = mpsc::channel();
        self.send(Command::Flush(reply));
        answer.recv().unwrap_or_default()
    }

    fn send(&self, command: Command) {
        if let Some(commands) = &self.commands
            && commands.send(command).is_err()
        {
            tracing::error!("the autosave worker has stopped; edits are not being saved");
        }
    }
}

impl Drop for Autosave {
    fn drop(&mut self) {
        // Closing the channel makes the worker write what is pending and stop.
        self.commands = None;
        if let Some(worker) = self.worker.take()
            && worker.join().is_err()
        {
            tracing::error!("the autosave worker panicked");
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.
mod tests {
    use super::SaveProblem;

    /// A write to a full device (Linux's /dev/full answers every write with ENOSPC) is told
    /// as "disk full", which the status bar keeps until a save succeeds.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_device_is_told_as_disk_full() {
        use std::io::Write;
        let mut device = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("Linux has /dev/full");
        let e = device
            .write_all(&[0u8; 4096])
            .and_then(|()| device.flush())
            .expect_err("the device is full");
        assert_eq!(SaveProblem::of_io(&e), SaveProblem::DiskFull);
        assert_eq!(SaveProblem::of_io(&e).to_string(), "disk full");
        let other = std::io::Error::other("something else");
        assert_eq!(SaveProblem::of_io(&other), SaveProblem::Other);
    }
}
