//! What the background work finished: the workbench's own jobs (opening a dataset, file
//! dialogs, Save as…, proposals, the rest of the demo, a conflict's file, closing a replaced
//! dataset) end in a [`Finished`] action; autosave's events, the loader and the workers that
//! keep their own progress are collected once per frame.

use std::path::PathBuf;

use crate::annotate::{DiskVersion, Document, FrameKey, Rescan, Resolution, SaveEvent};

use super::actions::JobKey;
use super::app::{Proposals, Workbench};
use super::messages::Level;
use super::opening::Source;
use super::predict::ModelSource;
use super::transfer::PickFor;

/// What a background job of the workbench itself ended with (the subsystems' jobs end in their
/// own actions), applied by [`Workbench::apply_finished`].
pub enum Finished {
    /// A dataset was opened, or could not be.
    Opened {
        source: Source,
        outcome: Result<Box<Document>, String>,
    },
    /// A file dialog gave a path for `purpose` (or nothing).
    Picked {
        purpose: PickFor,
        outcome: Result<Option<PathBuf>, String>,
    },
    /// Save as… wrote this many frames into this folder.
    SavedAs(Result<(usize, PathBuf), String>),
    /// Copy from the previous frame found these proposals.
    Proposals(Result<Proposals, String>),
    /// A replaced dataset is closed.
    Closed(Result<(), String>),
    /// The rest of the demo is on disk, its new frames read.
    Demo(Result<Rescan, String>),
    /// A save conflict's file was read: its resolution can be applied.
    ConflictRead {
        key: FrameKey,
        resolution: Resolution,
        outcome: Result<Option<DiskVersion>, String>,
    },
}

impl Workbench {
    /// Applies what a job ended with.
    pub(super) fn apply_finished(&mut self, finished: Finished) {
        match finished {
            Finished::Opened { source, outcome } => {
                self.opening = None;
                match outcome {
                    Ok(doc) => {
                        self.install(*doc);
                        self.complete_demo_if_needed(&source);
                    }
                    Err(e) => {
                        let what = source.describe();
                        self.message(Level::Error, format!("cannot open {what}: {e}"));
                    }
                }
            }
            Finished::Picked { purpose, outcome } => match outcome {
                Ok(Some(path)) => self.picked(purpose, path),
                Ok(None) => self.message(
                    Level::Info,
                    "Nothing picked (where no file dialog is available, type the path into the \
                     field, or drop a dataset folder on the window)"
                        .into(),
                ),
                Err(e) => self.message(Level::Error, e),
            },
            Finished::SavedAs(Ok((n, target))) => {
                self.message(
                    Level::Info,
                    format!(
                        "Wrote {n} frames in stemmark's format into {}; opening it",
                        target.display()
                    ),
                );
                self.open(Source::Path(target));
            }
            Finished::Proposals(Ok(proposals)) => self.show_proposals(proposals),
            Finished::Demo(outcome) => self.demo_completed(outcome),
            Finished::ConflictRead {
                key,
                resolution,
                outcome,
            } => self.conflict_file_read(key, resolution, outcome),
            Finished::Closed(Ok(())) => {}
            Finished::SavedAs(Err(e)) | Finished::Proposals(Err(e)) | Finished::Closed(Err(e)) => {
                self.message(Level::Error, e);
            }
        }
    }

    /// Collects what autosave and the long-lived workers (the loader, the model thread) did
    /// since the last frame; once a trained model is loaded, it is run and compared.
    pub(super) fn poll_background(&mut self) {
        let events = self
            .doc
            .as_mut()
            .map(Document::poll_saves)
            .unwrap_or_default();
        for event in events {
            match &event {
                SaveEvent::Saved { key, .. } => self.messages.saved(key),
                SaveEvent::Failed { key, problem, .. } => {
                    self.messages.save_failed(key, *problem, event.to_string());
                }
                SaveEvent::Conflict { .. } => self.message(Level::Error, event.to_string()),
            }
        }
        if let Some(message) = self.loader.restart_if_dead() {
            self.message(Level::Error, message);
        }
        for key in self.loader.poll() {
            if self.current_key().as_ref() == Some(&key) {
                self.repaint.request();
            }
        }
        if self.loader.check_due()
            && let Some(key) = self.current_key()
            && let Some(frame) = self.current_frame_files()
        {
            self.recheck_images(&key, &frame);
        }
        self.poll_model();
        self.compare_after_training();
    }

    /// The demo opened with only its first frames: the rest is generated in a job.
    fn complete_demo_if_needed(&mut self, source: &Source) {
        let Source::Demo(dir) = source else {
            return;
        };
        if !super::opening::demo_incomplete(dir) || self.jobs.is_running(JobKey::Demo) {
            return;
        }
        let Some(doc) = &self.doc else {
            return;
        };
        let dir = dir.clone();
        let root = doc.dataset.root.clone();
        let known = doc.frame_keys();
        let job = self.jobs.spawn(
            JobKey::Demo,
            "Generating the demo",
            move |progress| {
                super::opening::complete_demo(&dir, &|done, total| progress.set(done, total))?;
                // The new frames are read here too, off the UI thread.
                Rescan::read(&root, &known).map_err(|e| e.to_string())
            },
            |outcome| Finished::Demo(outcome.and_then(|r| r)).into(),
        );
        match job {
            Ok(()) => {
                self.message(
                    Level::Info,
                    "The demo's first frames are ready; the other frames and sequences are being \
                     generated (see the status bar) and appear when done"
                        .into(),
                );
            }
            Err(e) => self.message(Level::Error, e),
        }
    }

    /// The rest of the demo is on disk: the document takes in its frames.
    fn demo_completed(&mut self, outcome: Result<Rescan, String>) {
        // Only into the demo: the user may have opened another dataset meanwhile.
        let rescanned = outcome.map(|rescan| match self.doc.as_mut() {
            Some(doc) if doc.dataset.root == rescan.root() => doc.take_rescan(rescan),
            _ => 0,
        });
        match rescanned {
            Ok(added) => {
                let sequences = self.doc.as_ref().map_or(0, |d| d.dataset.sequences.len());
                self.message(
                    Level::Info,
                    format!(
                        "The demo is complete: {}, {} added",
                        super::messages::count(sequences, "sequence", "sequences"),
                        super::messages::count(added, "frame", "frames")
                    ),
                );
            }
            Err(e) => self.message(
                Level::Error,
                format!("Cannot generate the rest of the demo dataset (restart to try again): {e}"),
            ),
        }
    }

    /// Whether the rest of the demo is still being generated.
    pub fn is_completing_demo(&self) -> bool {
        self.jobs.is_running(JobKey::Demo)
    }

    /// Puts a path picked in a file dialog where it was asked for.
    fn picked(&mut self, purpose: PickFor, path: PathBuf) {
        match purpose {
            PickFor::Dataset => self.open(Source::Path(path)),
            PickFor::SplitOutput => self.split_dialog.out = path.display().to_string(),
            PickFor::Interchange => self.interchange.path = path.display().to_string(),
            PickFor::OwnImages(field) => self.own_images_picked(field, &path),
            PickFor::Predictions => {
                self.review.folder_input = path.display().to_string();
                self.open_predictions_folder(path);
            }
            PickFor::ComparePredictions => {
                let name = path.file_name().map_or_else(
                    || path.display().to_string(),
                    |n| n.to_string_lossy().into(),
                );
                self.apply_review(super::review::ReviewAction::CompareFolder { dir: path, name });
            }
            PickFor::Map(slot) => self.read_map_file(slot, path),
            PickFor::Model => {
                self.model.path_input = path.display().to_string();
                self.use_model(ModelSource::File(path));
            }
        }
    }
}
