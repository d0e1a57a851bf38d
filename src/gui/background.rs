//! What the background work finished since the last UI frame, collected once per frame: the
//! dataset being opened, autosave's events, the loader, proposals, file dialogs, Save as…, the
//! rest of the demo, the dialogs' jobs and the model.

use std::path::PathBuf;

use crate::annotate::{Document, Rescan, SaveEvent};

use super::app::Workbench;
use super::jobs::{Job, take_finished};
use super::messages::Level;
use super::opening::Source;
use super::predict::ModelSource;
use super::transfer::PickFor;

impl Workbench {
    /// Collects what the background work finished since the last frame.
    pub(super) fn poll_background(&mut self) {
        if let Some(opening) = &mut self.opening {
            let what = opening.source.describe();
            let source = opening.source.clone();
            if let Some(outcome) = opening.job.finished() {
                let outcome = outcome.and_then(|r| r);
                self.opening = None;
                match outcome {
                    Ok(doc) => {
                        self.install(doc);
                        self.complete_demo_if_needed(&source);
                    }
                    Err(e) => self.message(Level::Error, format!("cannot open {what}: {e}")),
                }
            }
        }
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
        match take_finished(&mut self.proposal_job) {
            Some(Ok(proposals)) => self.show_proposals(proposals),
            Some(Err(e)) => self.message(Level::Error, e),
            None => {}
        }
        self.poll_picker();
        self.poll_conflict_read();
        match take_finished(&mut self.save_as_job) {
            Some(Ok(Ok((n, target)))) => {
                self.message(
                    Level::Info,
                    format!(
                        "Wrote {n} frames in stemmark's format into {}; opening it",
                        target.display()
                    ),
                );
                self.open(Source::Path(target));
            }
            Some(Ok(Err(e)) | Err(e)) => self.message(Level::Error, e),
            None => {}
        }
        let mut closed = Vec::new();
        self.closing.retain_mut(|job| match job.finished() {
            None => true,
            Some(outcome) => {
                closed.extend(outcome.err());
                false
            }
        });
        for e in closed {
            self.message(Level::Error, e);
        }
        self.poll_demo();
        self.poll_interchange();
        self.poll_new_dataset();
        self.poll_add_sequence();
        self.poll_split_export();
        self.poll_model();
        self.poll_training();
    }

    /// The demo opened with only its first frames: the rest is generated in a job.
    fn complete_demo_if_needed(&mut self, source: &Source) {
        let Source::Demo(dir) = source else {
            return;
        };
        if !super::opening::demo_incomplete(dir) || self.demo_job.is_some() {
            return;
        }
        let Some(doc) = &self.doc else {
            return;
        };
        let dir = dir.clone();
        let root = doc.dataset.root.clone();
        let known = doc.frame_keys();
        let job = Job::spawn("Generating the demo", &self.repaint, move |progress| {
            super::opening::complete_demo(&dir, &|done, total| progress.set(done, total))?;
            // The new frames are read here too, off the UI thread.
            Rescan::read(&root, &known).map_err(|e| e.to_string())
        });
        match job {
            Ok(job) => {
                self.message(
                    Level::Info,
                    "The demo's first frames are ready; the other frames and sequences are being \
                     generated (see the status bar) and appear when done"
                        .into(),
                );
                self.demo_job = Some(job);
            }
            Err(e) => self.message(Level::Error, e),
        }
    }

    /// The rest of the demo is on disk: the document takes in its frames.
    fn poll_demo(&mut self) {
        let outcome = match take_finished(&mut self.demo_job) {
            Some(Ok(outcome)) => outcome,
            Some(Err(e)) => Err(e),
            None => return,
        };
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
        self.demo_job.is_some()
    }

    /// The path a file dialog gave goes where it was asked for.
    fn poll_picker(&mut self) {
        let Some((purpose, job)) = &mut self.picker else {
            return;
        };
        let purpose = *purpose;
        let Some(outcome) = job.finished() else {
            return;
        };
        self.picker = None;
        match outcome {
            Ok(Some(path)) => self.picked(purpose, path),
            Ok(None) => self.message(
                Level::Info,
                "Nothing picked (where no file dialog is available, type the path into the \
                 field, or drop a dataset folder on the window)"
                    .into(),
            ),
            Err(e) => self.message(Level::Error, e),
        }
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
