//! The autosave worker's thread: per-frame state, the debounce, the conflict check before each
//! write, and the change state kept up to date with what it writes.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::time::Instant;

use super::{AutosaveOptions, Command, FlushReport, PathOf, SaveEvent, SaveProblem, Target};
use crate::annotate::FrameKey;
use crate::annotate::changes::{ChangeState, Fingerprint};
use crate::dataset::document;
use crate::dataset::error::Violations;
use crate::dataset::io::write_atomic;
use crate::dataset::{DatasetMeta, FrameAnnotation, check_annotation};

#[derive(Default)]
struct FrameState {
    /// What the file held when last loaded or written by us, or at the start of the session;
    /// `None` inside: no file. `None` outside: not known (the first write takes what is there).
    baseline: Option<Option<Fingerprint>>,
    pending: Option<Pending>,
    last_write: Option<Instant>,
    retry_at: Option<Instant>,
    in_conflict: bool,
    /// Write once over a conflicting file.
    force: bool,
    /// Where a flush kept the pending edit beside the conflicting file, and whether what is
    /// kept there is the pending edit (a newer edit is kept again, in the same file).
    kept: Option<PathBuf>,
    kept_current: bool,
}

struct Pending {
    ann: Box<FrameAnnotation>,
    since: Instant,
}

pub(super) struct Worker {
    root: PathBuf,
    meta: Option<DatasetMeta>,
    path_of: PathOf,
    options: AutosaveOptions,
    frames: HashMap<FrameKey, FrameState>,
    change_state: Option<ChangeState>,
    change_state_dirty: bool,
    events: Sender<SaveEvent>,
}

enum WriteOutcome {
    Written,
    Failed,
    Conflict,
}

impl Worker {
    pub(super) fn new(
        target: Target,
        change_state: Option<ChangeState>,
        options: AutosaveOptions,
        events: Sender<SaveEvent>,
    ) -> Self {
        Self {
            root: target.root,
            meta: target.meta,
            path_of: target.path_of,
            options,
            frames: HashMap::new(),
            change_state,
            change_state_dirty: true,
            events,
        }
    }

    pub(super) fn run(&mut self, commands: &Receiver<Command>) {
        self.write_change_state();
        loop {
            let due = self.next_due();
            if due.is_none() && self.change_state_dirty {
                // Idle: settle the state file (written files back to one fingerprint).
                self.write_change_state();
            }
            let command = match due {
                Some(due) => {
                    let wait = due.saturating_duration_since(Instant::now());
                    match commands.recv_timeout(wait) {
                        Ok(command) => Some(command),
                        Err(RecvTimeoutError::Timeout) => None,
                        Err(RecvTimeoutError::Disconnected) => break,
                    }
                }
                None => match commands.recv() {
                    Ok(command) => Some(command),
                    Err(_) => break,
                },
            };
            if let Some(command) = command {
                self.handle(command);
            }
            self.write_due(Instant::now(), false);
        }
        // The UI has gone: write what is pending (once; a failure now cannot be retried), and
        // keep the edits of frames in conflict beside their files.
        self.write_due(Instant::now(), true);
        let (meta, path_of) = (self.meta.as_ref(), &self.path_of);
        for (key, frame) in &mut self.frames {
            if let (Some(pending), true, false) =
                (&frame.pending, frame.in_conflict, frame.kept_current)
            {
                frame.kept = keep_beside(&path_of(key), frame.kept.take(), &pending.ann, meta);
                frame.kept_current = frame.kept.is_some();
            }
        }
        for (key, frame) in &self.frames {
            if frame.kept_current {
                continue;
            }
            if frame.pending.is_some() {
                let path = (self.path_of)(key);
                tracing::warn!(
                    "frame {key} was not saved (failed or in conflict) when autosave stopped: {}",
                    path.display()
                );
            }
        }
    }

    fn handle(&mut self, command: Command) {
        match command {
            Command::Save(key, ann) => {
                let frame = self.frame(key);
                let since = frame
                    .pending
                    .as_ref()
                    .map_or_else(Instant::now, |p| p.since);
                frame.pending = Some(Pending { ann, since });
                frame.kept_current = false;
            }
            Command::Loaded(key, fingerprint) => {
                // What the session loaded is accepted: a file reloaded after another program
                // changed it is not reported again at the next start.
                if let (Some(state), Some(fingerprint)) = (&mut self.change_state, fingerprint) {
                    let path = (self.path_of)(&key);
                    if state.fingerprint(&self.root, &path) != Some(fingerprint) {
                        state.record(&self.root, &path, fingerprint);
                        self.change_state_dirty = true;
                    }
                }
                let frame = self.frame(key);
                *frame = FrameState {
                    baseline: Some(fingerprint),
                    last_write: frame.last_write,
                    ..FrameState::default()
                };
            }
            Command::Overwrite(key) => {
                let frame = self.frame(key);
                if frame.in_conflict {
                    frame.in_conflict = false;
                    frame.force = true;
                    frame.retry_at = None;
                }
                frame.drop_kept();
            }
            Command::Discard(key) => {
                let frame = self.frame(key);
                frame.pending = None;
                frame.in_conflict = false;
                frame.force = false;
                frame.retry_at = None;
                // The UI reloads and reports the new baseline; until then, nothing to compare.
                frame.baseline = None;
                frame.drop_kept();
            }
            Command::Check(key) => {
                let path = (self.path_of)(&key);
                let frame = self.frame(key.clone());
                let Some(baseline) = frame.baseline else {
                    return;
                };
                if frame.in_conflict {
                    return;
                }
                if let Ok(on_disk) = Fingerprint::of_file(&path)
                    && on_disk != baseline
                {
                    frame.in_conflict = true;
                    let _ = self.events.send(SaveEvent::Conflict { key, path });
                }
            }
            Command::Flush(reply) => {
                self.write_due(Instant::now(), true);
                let mut report = FlushReport::default();
                let (meta, path_of) = (self.meta.as_ref(), &self.path_of);
                for (key, frame) in &mut self.frames {
                    let Some(pending) = &frame.pending else {
                        continue;
                    };
                    if frame.in_conflict {
                        // A flush comes before a quit: the workbench's version must not be lost
                        // to the file another program changed, nor replace it unasked.
                        if !frame.kept_current {
                            frame.kept =
                                keep_beside(&path_of(key), frame.kept.take(), &pending.ann, meta);
                            frame.kept_current = frame.kept.is_some();
                        }
                        if let Some(kept) = &frame.kept {
                            report.kept.push((key.clone(), kept.clone()));
                        }
                        report.conflicts.push(key.clone());
                    } else {
                        // The write failed even now (a full disk): the edit goes outside.
                        if let Some(folder) = &self.options.recovery {
                            let kept = checked_bytes(&path_of(key), &pending.ann, meta).and_then(
                                |bytes| {
                                    super::super::recovery::keep(folder, &self.root, key, &bytes)
                                        .map_err(|e| e.to_string())
                                },
                            );
                            match kept {
                                Ok(path) => {
                                    tracing::warn!(
                                        "frame {key} could not be saved: its edit is kept in {}",
                                        path.display()
                                    );
                                    report.recovered.push((key.clone(), path));
                                }
                                Err(e) => tracing::error!(
                                    "frame {key} could not be saved, nor kept in {}: {e}",
                                    folder.display()
                                ),
                            }
                        }
                        report.failed.push(key.clone());
                    }
                }
                report.conflicts.sort();
                report.failed.sort();
                report.kept.sort();
                report.recovered.sort();
                let _ = reply.send(report);
            }
        }
    }

    /// The state of a frame, created on first use with the baseline this session recorded for
    /// its file, if any (taken now, before any write of this frame changes the change state).
    fn frame(&mut self, key: FrameKey) -> &mut FrameState {
        let (root, path_of, change_state) = (&self.root, &self.path_of, &self.change_state);
        self.frames.entry(key).or_insert_with_key(|key| {
            let recorded = change_state
                .as_ref()
                .and_then(|s| s.fingerprint(root, &path_of(key)));
            FrameState {
                baseline: recorded.map(Some),
                ..FrameState::default()
            }
        })
    }

    /// When the next pending frame falls due, if any.
    fn next_due(&self) -> Option<Instant> {
        self.frames.values().filter_map(|f| self.due(f)).min()
    }

    fn due(&self, frame: &FrameState) -> Option<Instant> {
        let pending = frame.pending.as_ref()?;
        if frame.in_conflict {
            return None;
        }
        let mut due = pending.since + self.options.quiet;
        if let Some(last) = frame.last_write {
            due = due.max(last + self.options.quiet);
        }
        if let Some(retry) = frame.retry_at {
            due = due.max(retry);
        }
        Some(due)
    }

    /// Writes the frames due by `now` (all pending ones with `all`).
    fn write_due(&mut self, now: Instant, all: bool) {
        let mut keys: Vec<FrameKey> = self
            .frames
            .iter()
            .filter(|(_, f)| {
                f.pending.is_some()
                    && !f.in_conflict
                    && (all || self.due(f).is_some_and(|d| d <= now))
            })
            .map(|(k, _)| k.clone())
            .collect();
        if keys.is_empty() {
            return;
        }
        keys.sort();
        // Record the new contents as accepted before writing them (see `changes`), in one
        // write of the state file for the whole batch.
        let mut batch: Vec<(FrameKey, PathBuf, Vec<u8>)> = Vec::with_capacity(keys.len());
        for key in keys {
            let Some(frame) = self.frames.get_mut(&key) else {
                continue;
            };
            let Some(pending) = frame.pending.as_ref() else {
                continue;
            };
            let path = (self.path_of)(&key);
            match checked_bytes(&path, &pending.ann, self.meta.as_ref()) {
                Ok(bytes) => batch.push((key, path, bytes)),
                Err(message) => {
                    // A bug upstream (edits are validated); never write it, keep it, retry.
                    frame.retry_at = Some(now + self.options.retry_after);
                    let _ = self.events.send(SaveEvent::Failed {
                        key,
                        path,
                        message,
                        problem: SaveProblem::Other,
                    });
                }
            }
        }
        if let Some(state) = &mut self.change_state {
            for (_, path, bytes) in &batch {
                state.record_pending(&self.root, path, Fingerprint::of_bytes(bytes));
            }
            self.change_state_dirty = true;
            self.write_change_state();
        }
        for (key, path, bytes) in batch {
            match self.write_frame(&key, &path, &bytes) {
                WriteOutcome::Written => {
                    if let Some(state) = &mut self.change_state {
                        state.record(&self.root, &path, Fingerprint::of_bytes(&bytes));
                        self.change_state_dirty = true;
                    }
                }
                WriteOutcome::Failed | WriteOutcome::Conflict => {}
            }
        }
        // The entries of written files now hold one fingerprint; the state file is brought up to
        // date with the next batch or when the worker goes idle (the two-fingerprint state on
        // disk is safe meanwhile).
    }

    fn write_frame(&mut self, key: &FrameKey, path: &Path, bytes: &[u8]) -> WriteOutcome {
        let now = Instant::now();
        let Some(frame) = self.frames.get_mut(key) else {
            return WriteOutcome::Failed;
        };
        let on_disk = match Fingerprint::of_file(path) {
            Ok(on_disk) => on_disk,
            Err(e) => {
                frame.retry_at = Some(now + self.options.retry_after);
                let _ = self.events.send(SaveEvent::Failed {
                    key: key.clone(),
                    path: path.to_owned(),
                    message: format!("cannot read the file to check it: {e}"),
                    problem: SaveProblem::of_io(&e),
                });
                return WriteOutcome::Failed;
            }
        };
        // A file the user made read-only is not replaced (a rename over it would succeed).
        if std::fs::metadata(path).is_ok_and(|m| m.permissions().readonly()) {
            frame.retry_at = Some(now + self.options.retry_after);
            let _ = self.events.send(SaveEvent::Failed {
                key: key.clone(),
                path: path.to_owned(),
                message: "the annotation file is read-only, so it is not written (make it \
                          writable and the edits are saved)"
                    .to_owned(),
                problem: SaveProblem::ReadOnly,
            });
            return WriteOutcome::Failed;
        }
        // Not told what was loaded, nor recorded at the start of the session: what is there now.
        let baseline = frame.baseline.unwrap_or(on_disk);
        if on_disk != baseline && !frame.force {
            frame.in_conflict = true;
            let _ = self.events.send(SaveEvent::Conflict {
                key: key.clone(),
                path: path.to_owned(),
            });
            return WriteOutcome::Conflict;
        }
        let written = path
            .parent()
            .map_or(Ok(()), std::fs::create_dir_all)
            .and_then(|()| write_atomic(path, bytes));
        match written {
            Ok(()) => {
                frame.baseline = Some(Some(Fingerprint::of_bytes(bytes)));
                frame.pending = None;
                frame.last_write = Some(now);
                frame.retry_at = None;
                frame.force = false;
                let _ = self.events.send(SaveEvent::Saved {
                    key: key.clone(),
                    path: path.to_owned(),
                });
                WriteOutcome::Written
            }
            Err(e) => {
                frame.retry_at = Some(now + self.options.retry_after);
                let _ = self.events.send(SaveEvent::Failed {
                    key: key.clone(),
                    path: path.to_owned(),
                    message: e.to_string(),
                    problem: SaveProblem::of_io(&e),
                });
                WriteOutcome::Failed
            }
        }
    }

    fn write_change_state(&mut self) {
        let Some(state) = &self.change_state else {
            return;
        };
        match state.save(&self.root) {
            Ok(()) => self.change_state_dirty = false,
            Err(e) => tracing::warn!("{e}"),
        }
    }
}

/// The bytes of an annotation file after the checks of the dataset's own save
/// (`crate::dataset::save_annotation_file`: frame checks with `meta`, polygon SEPs re-derived,
/// schema), serialised as `crate::dataset::io::write_json_atomic` writes them.
fn checked_bytes(
    path: &Path,
    ann: &FrameAnnotation,
    meta: Option<&DatasetMeta>,
) -> Result<Vec<u8>, String> {
    let mut ann = ann.clone();
    let violations = check_annotation(&mut ann, meta, None);
    if !violations.is_empty() {
        return Err(format!(
            "the annotation is not valid, not written: {}",
            Violations(violations)
        ));
    }
    document::checked_bytes(path, &ann).map_err(|e| e.to_string())
}

/// The prefix of the files that keep the workbench's version of a frame in conflict, beside its
/// annotation file: `.<frame>.kept-<unix seconds>.json`, hidden from dataset loaders.
pub const KEPT_PREFIX: &str = ".";
/// Their infix.
pub const KEPT_INFIX: &str = ".kept-";

impl FrameState {
    /// The conflict is resolved (the workbench's version written, or the file's taken): the
    /// version kept beside goes.
    fn drop_kept(&mut self) {
        if let Some(kept) = self.kept.take()
            && let Err(e) = std::fs::remove_file(&kept)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            tracing::warn!("cannot remove {}: {e}", kept.display());
        }
        self.kept_current = false;
    }
}

/// Writes `ann` beside `path`, into `earlier` (where an older edit of the frame was kept) or a
/// new `.<stem>.kept-<unix seconds>.json`; `None` when it cannot be written (logged).
fn keep_beside(
    path: &Path,
    earlier: Option<PathBuf>,
    ann: &FrameAnnotation,
    meta: Option<&DatasetMeta>,
) -> Option<PathBuf> {
    let stem = path.file_stem()?.to_string_lossy().into_owned();
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let kept = earlier.unwrap_or_else(|| {
        path.with_file_name(format!("{KEPT_PREFIX}{stem}{KEPT_INFIX}{secs}.json"))
    });
    let written = checked_bytes(&kept, ann, meta)
        .and_then(|bytes| write_atomic(&kept, &bytes).map_err(|e| e.to_string()));
    match written {
        Ok(()) => {
            tracing::warn!(
                "{} changed on disk while the workbench had edits of it: the workbench's version \
                 is kept in {}",
                path.display(),
                kept.display()
            );
            Some(kept)
        }
        Err(e) => {
            tracing::error!(
                "cannot keep the workbench's version of {}: {e}",
                path.display()
            );
            None
        }
    }
}
