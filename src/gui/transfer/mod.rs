//! The transfer dialogs: "Export split…" (training data with the paper's augmentation, DESIGN
//! §4.5, in [`split_export`]), "Import…" / "Export…" (annotations as LabelMe, COCO or CVAT
//! 1.1, in [`interchange`]), and the user's own camera images: "New dataset…"
//! ([`new_dataset`]) and "Add sequence…" ([`add_sequence`]).
//!
//! Both work from the annotations in memory, so what leaves the workbench is what the user sees,
//! even in the second before autosave writes it; an import becomes one undoable step per frame
//! through the editing service and reaches the disk through autosave like any other edit. The
//! file work (reading and checking the files to import, writing exports, the split export) runs
//! in background jobs; a cancelled split export resumes when it is run again into the same
//! folder.

pub mod add_sequence;
pub mod interchange;
pub mod new_dataset;
pub mod split_export;

pub use add_sequence::{AddSequenceDialog, SourceKind};
pub use interchange::{InterchangeDialog, InterchangeMode};
pub use new_dataset::NewDatasetDialog;
pub use split_export::{PlanPreview, SplitDialog, SplitPreview};

use std::path::PathBuf;

use super::actions::JobKey;
use super::app::Workbench;
use super::messages::Level;

/// What a picked path is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PickFor {
    Dataset,
    SplitOutput,
    Interchange,
    Model,
    Predictions,
    /// A predictions folder to compare the reviewed ones with.
    ComparePredictions,
    /// A map file for the map view.
    Map(super::maps::MapSlot),
    /// A path field of the new dataset or add sequence dialog.
    OwnImages(PathField),
}

/// The path fields of the new dataset and add sequence dialogs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathField {
    NewDatasetFolder,
    Rgb,
    Nir,
    Rgbn,
    Poses,
}

/// A step of the new dataset and add sequence dialogs, run after the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OwnImagesStep {
    /// Write the new dataset's `dataset.json` and open it.
    CreateDataset,
    /// Pair the camera folders' images and check them, writing nothing.
    PlanSequence,
    /// Write the planned sequence into the open dataset.
    AddSequence,
}

/// What a transfer dialog's job ended with, applied by [`Workbench::apply_transfer`].
pub enum TransferDone {
    /// The interchange dialog's import (read and checked, to go into the frames) or export.
    Interchange(Result<interchange::Transfer, String>),
    /// The new dataset's folder, written.
    NewDataset(Result<PathBuf, String>),
    /// Add sequence…'s pairing, or the sequence written.
    AddSequence(Result<Box<add_sequence::SequenceJob>, String>),
    /// The split dialog's preview of these settings.
    SplitPreview(Box<(split_export::PreviewKey, Result<PlanPreview, String>)>),
    /// The dataset's `splits.json`, read (`None`: it has none).
    SplitsRead(Result<Option<crate::export::SplitSpec>, String>),
    /// The splits saved into `splits.json`: the dialog's outcome line.
    SplitsSaved((Level, String)),
    /// The split export ended after this long.
    SplitExported {
        outcome: Result<crate::export::ExportSummary, String>,
        seconds: f64,
    },
}

impl From<TransferDone> for super::actions::Action {
    fn from(done: TransferDone) -> Self {
        Self::Transfer(done)
    }
}

/// Bytes for people: 3.6 GB, 512 MB, 20 kB.
pub fn human_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.0} MB", b / 1e6)
    } else {
        format!("{:.0} kB", (b / 1e3).ceil())
    }
}

impl Workbench {
    /// Applies what a transfer dialog's job ended with.
    pub(in crate::gui) fn apply_transfer(&mut self, done: TransferDone) {
        match done {
            TransferDone::Interchange(done) => self.interchange_done(done),
            TransferDone::NewDataset(created) => self.new_dataset_created(created),
            TransferDone::AddSequence(done) => self.sequence_job_done(done.map(|done| *done)),
            TransferDone::SplitPreview(planned) => {
                let (key, preview) = *planned;
                self.split_preview_planned(key, preview);
            }
            TransferDone::SplitsRead(read) => self.splits_file_read(read),
            TransferDone::SplitsSaved(outcome) => self.split_dialog.outcome = Some(outcome),
            TransferDone::SplitExported { outcome, seconds } => {
                self.split_exported(outcome, seconds);
            }
        }
    }

    /// Brings the open dialogs up to date before they are drawn: the split dialog follows the
    /// open dataset and its preview the settings.
    pub(in crate::gui) fn update_dialogs(&mut self) {
        if self.split_dialog.open {
            // Another dataset may have been opened since the dialog was: start over for it.
            if let Some(doc) = &self.doc {
                self.split_dialog.prepare(&doc.dataset, &mut self.jobs);
            }
            self.refresh_split_preview();
        }
    }
}

/// Draws the dialogs that are open: each changes only its own form and pushes the rest.
pub fn ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let out = &mut app.actions;
    let jobs = &app.jobs;
    if app.split_dialog.open {
        split_export::ui(&mut app.split_dialog, app.doc.as_ref(), jobs, ui, out);
    }
    if app.interchange.open {
        let running = jobs.is_running(JobKey::Interchange);
        interchange::ui(&mut app.interchange, running, ui, out);
    }
    if app.new_dataset.open {
        let running = jobs.is_running(JobKey::NewDataset);
        new_dataset::ui(&mut app.new_dataset, running, ui, out);
    }
    if app.add_sequence.open {
        let running = jobs.is_running(JobKey::AddSequence);
        add_sequence::ui(&mut app.add_sequence, app.doc.as_ref(), running, ui, out);
    }
}

/// The outcome line of a dialog, coloured by its level.
pub(in crate::gui) fn outcome_ui(ui: &mut egui::Ui, outcome: Option<&(Level, String)>) {
    if let Some((level, text)) = outcome {
        let color = match level {
            Level::Info => ui.visuals().text_color(),
            Level::Warning => crate::gui::theme::WARNING_TEXT,
            Level::Error => crate::gui::theme::ERROR_TEXT,
        };
        ui.colored_label(color, text.as_str());
    }
}

/// Where a dialog first opens: over the canvas, clear of the menu, the tool bar and the dataset
/// browser, so their buttons stay reachable while it is open.
pub(in crate::gui) fn dialog_origin(ui: &egui::Ui) -> egui::Pos2 {
    ui.ctx().content_rect().left_top() + egui::vec2(260.0, 90.0)
}
