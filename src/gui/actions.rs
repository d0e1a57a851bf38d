//! What the panels ask for, as [`Action`]s with their payloads, and [`Workbench::apply`], the one
//! place where they change the state: once per UI frame, after the panels are drawn.
//!
//! A panel reads the state and pushes actions; it never edits an annotation, switches the frame
//! or starts background work itself. [`Command`]s (the user-facing commands with labels and
//! shortcuts, for menus, buttons, keys and F1) are one kind of action.

use std::collections::BTreeSet;
use std::path::PathBuf;

use crate::annotate::{Edit, FrameKey, Resolution};

use super::app::Workbench;
use super::background::Finished;
use super::command::Command;
use super::jobs::Tasks;
use super::messages::Level;
use super::opening::Source;
use super::tools::{ToolEffect, ToolInput, ToolKind};
use super::transfer::{OwnImagesStep, PickFor};
use super::view::{Adjust, MarkerStyle};

/// One thing a panel asks for.
#[must_use]
pub enum Action {
    /// A user-facing command (menu, button, key).
    Command(Command),
    /// Show frame `frame` of sequence `seq`.
    GoTo {
        seq: usize,
        frame: usize,
    },
    /// Open a dataset.
    Open(Source),
    /// An edit of the frame on screen.
    Edit(Edit),
    /// What a tool returned (an edit, an interaction boundary, a selection, a hint).
    Tool(ToolEffect),
    /// Accept one proposal (by its index) or all of them.
    AcceptProposal(Option<usize>),
    /// Resolve a save conflict.
    ResolveConflict {
        key: FrameKey,
        resolution: Resolution,
    },
    /// Open a native file dialog for `purpose`.
    PickPath {
        purpose: PickFor,
        folder: bool,
        title: String,
    },
    /// Save the split dialog's assignment into the dataset's `splits.json`.
    SaveSplits,
    /// Start or cancel the split export.
    StartSplitExport,
    CancelSplitExport,
    /// Run the import or export of the interchange dialog.
    RunInterchange,
    /// A step of the new dataset or add sequence dialog.
    OwnImages(OwnImagesStep),
    /// Stop the model's sequence run.
    CancelModelRun,
    /// Show error `n` of the review (the gallery's order), zoomed on it.
    GoToError(usize),
    /// An error to show over the canvas.
    CanvasError(String),
    /// Pan the canvas so that this image point is at its centre.
    CenterView(egui::Pos2),
    /// What the map view's widgets ask for.
    Maps(super::maps::MapAction),
    /// What the training windows ask for.
    Train(super::train::TrainAction),
    /// What the review panel's widgets ask for.
    Review(super::review::ReviewAction),
    /// A setting a panel's widget changed.
    Set(Setting),
    /// What a background job of the workbench itself ended with.
    Finished(Box<Finished>),
    /// A training's job ended.
    TrainDone(Box<super::train::TrainResult>),
    /// What a map view job ended with.
    MapsDone(super::maps::MapsDone),
    /// What a review job ended with.
    ReviewDone(super::review::ReviewDone),
    /// What a transfer dialog's job ended with.
    Transfer(super::transfer::TransferDone),
}

impl From<Finished> for Action {
    fn from(finished: Finished) -> Self {
        Self::Finished(Box::new(finished))
    }
}

/// The workbench's background jobs, each finishing into an [`Action`].
pub type Jobs = Tasks<JobKey, Action>;

/// What a background job is for: the registry runs at most one job per key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobKey {
    /// Opening a dataset.
    Opening,
    /// A native file dialog.
    FileDialog,
    /// Save as…, writing the dataset into a new folder.
    SaveAs,
    /// Copy from the previous frame: its proposals.
    Proposals,
    /// A save conflict's file being read before its resolution is applied.
    ConflictRead,
    /// The rest of the demo dataset being generated after its first frames are on screen.
    Demo,
    /// A dataset replaced by another one: waits for its autosave writer and removes its lock
    /// (the window's close waits for it). Numbered: several can run.
    Closing(u64),
    /// Review mode: reading a predictions folder to review, or to compare with.
    ReviewFolder,
    CompareFolder,
    /// Review mode: listing what Compare with can offer.
    CompareCandidates,
    /// Review mode: the error gallery's crops.
    Gallery,
    /// The map view: reading a map file into a slot, building a map into one, comparing the
    /// two, reading the poses of the sequence on screen.
    MapRead(super::maps::MapSlot),
    MapBuild(super::maps::MapSlot),
    MapCompare,
    MapPoses,
    /// The import or export of the interchange dialog.
    Interchange,
    /// Creating a new dataset for the user's own images.
    NewDataset,
    /// Adding a sequence of the user's own images.
    AddSequence,
    /// The split dialog: its plan preview, reading and saving `splits.json`, the export.
    SplitPreview,
    SplitsRead,
    SplitsSave,
    SplitExport,
    /// A training of the network on the dataset.
    Training,
}

impl JobKey {
    /// Whether the job's result is for the dataset open when it started (it is dropped when
    /// another dataset replaces that one). The split dialog's jobs are not: the dialog starts
    /// over for a dataset of another folder itself, and takes `splits.json` only into the
    /// dataset it was read for. Nor are the map view's maps and their comparison: a map, once
    /// built, is a file's content like any map opened.
    pub fn of_dataset(self) -> bool {
        match self {
            Self::Opening
            | Self::FileDialog
            | Self::SaveAs
            | Self::Demo
            | Self::Closing(_)
            | Self::MapRead(_)
            | Self::MapBuild(_)
            | Self::MapCompare
            | Self::Interchange
            | Self::NewDataset
            | Self::AddSequence
            | Self::SplitPreview
            | Self::SplitsRead
            | Self::SplitsSave
            | Self::SplitExport
            | Self::Training => false,
            Self::Proposals
            | Self::ConflictRead
            | Self::ReviewFolder
            | Self::CompareFolder
            | Self::CompareCandidates
            | Self::Gallery
            | Self::MapPoses => true,
        }
    }
}

/// A setting of the view, the overlays or a text field that a panel's widget changed: the panel
/// draws its widget on a copy and pushes the copy when the user changed it.
#[derive(Clone, Debug, PartialEq)]
pub enum Setting {
    Adjust(Adjust),
    Markers(MarkerStyle),
    /// The ground-truth overlay's σ and opacity, and whether its σ slider is being dragged.
    Overlay {
        sigma_px: f64,
        opacity: f32,
        dragging: bool,
    },
    /// The model's likelihood overlay: its opacity and whether its colours fit the map.
    ModelOverlay {
        opacity: f32,
        fit_colours: bool,
    },
    /// The model file typed in the side panel.
    ModelPath(String),
    /// The dataset folder typed in the menu bar.
    DatasetPath(String),
    /// The folder typed for Save as….
    SaveAsPath(String),
    /// The frame number typed into Go to frame.
    GoToText(String),
    /// The help window was closed by its button.
    HelpClosed,
}

impl Workbench {
    /// Applies one action. Every change the panels ask for goes through here.
    pub(super) fn apply(&mut self, action: Action, ctx: &egui::Context) {
        match action {
            Action::Command(command) => self.run_command(command, ctx),
            Action::GoTo { seq, frame } => self.go_to(seq, frame),
            Action::Open(source) => self.open(source),
            Action::Edit(edit) => {
                self.apply_edit(&edit);
            }
            Action::Tool(effect) => self.apply_effect(effect),
            Action::AcceptProposal(index) => self.accept_proposals(index),
            Action::ResolveConflict { key, resolution } => self.resolve_conflict(key, resolution),
            Action::PickPath {
                purpose,
                folder,
                title,
            } => self.pick_path(purpose, folder, &title),
            Action::SaveSplits => self.save_splits_file(),
            Action::StartSplitExport => self.start_split_export(),
            Action::CancelSplitExport => self.cancel_split_export(),
            Action::RunInterchange => self.run_interchange(),
            Action::OwnImages(step) => self.own_images_step(step),
            Action::CancelModelRun => self.cancel_model_run(),
            Action::GoToError(index) => self.go_to_error(index),
            Action::CanvasError(text) => self.canvas_error(text),
            Action::CenterView(at) => self.view.center_in_image = at,
            Action::Maps(action) => self.apply_map_action(action),
            Action::Train(action) => self.apply_train_action(action),
            Action::Review(action) => self.apply_review(action),
            Action::Set(setting) => self.apply_setting(setting),
            Action::Finished(finished) => self.apply_finished(*finished),
            Action::Transfer(done) => self.apply_transfer(done),
            Action::ReviewDone(done) => self.apply_review_done(done),
            Action::MapsDone(done) => self.apply_maps_done(done),
            Action::TrainDone(result) => self.training_ended(*result),
        }
    }

    fn apply_setting(&mut self, setting: Setting) {
        match setting {
            Setting::Adjust(adjust) => self.adjust = adjust,
            Setting::Markers(markers) => self.markers = markers,
            Setting::Overlay {
                sigma_px,
                opacity,
                dragging,
            } => {
                self.overlay.sigma_px = sigma_px;
                self.overlay.opacity = opacity;
                self.overlay.dragging = dragging;
            }
            Setting::ModelOverlay {
                opacity,
                fit_colours,
            } => {
                self.model.opacity = opacity;
                self.model.fit_colours = fit_colours;
            }
            Setting::ModelPath(path) => self.model.path_input = path,
            Setting::DatasetPath(text) => self.inputs.path = text,
            Setting::SaveAsPath(text) => self.inputs.save_as = text,
            Setting::GoToText(text) => self.inputs.goto = text,
            Setting::HelpClosed => self.help_open = false,
        }
    }

    /// Applies one command.
    pub fn run_command(&mut self, command: Command, ctx: &egui::Context) {
        match command {
            Command::OpenDataset => {
                let path = self.inputs.path.trim();
                if path.is_empty() {
                    self.pick_path(PickFor::Dataset, true, "Open a dataset folder");
                } else {
                    let path = PathBuf::from(path);
                    self.open(Source::Path(path));
                }
            }
            Command::SaveAs => self.save_as(),
            Command::Import => self.open_interchange(super::transfer::InterchangeMode::Import),
            Command::Export => self.open_interchange(super::transfer::InterchangeMode::Export),
            Command::ExportSplit => self.open_split_dialog(),
            Command::NewDataset => self.open_new_dataset(),
            Command::AddSequence => self.open_add_sequence(),
            Command::Undo => self.undo_redo(false),
            Command::Redo | Command::RedoAlt => self.undo_redo(true),
            Command::NextFrame => self.step_frame(1),
            Command::PreviousFrame => self.step_frame(-1),
            Command::FirstFrame => self.go_to(self.current.0, 0),
            Command::LastFrame => {
                let n = self
                    .doc
                    .as_ref()
                    .and_then(|d| d.dataset.sequences.get(self.current.0))
                    .map_or(0, |s| s.frames.len());
                self.go_to(self.current.0, n.saturating_sub(1));
            }
            Command::NextUnfinished => {
                if let Some((s, f)) = self
                    .doc
                    .as_ref()
                    .and_then(|d| d.next_unfinished_after(Some(self.current)))
                {
                    self.go_to(s, f);
                }
            }
            Command::PointTool => self.set_tool(ToolKind::Point),
            Command::PolygonTool => self.set_tool(ToolKind::Polygon),
            Command::SelectTool => self.set_tool(ToolKind::Select),
            Command::Class(n) => self.pick_class(n),
            Command::ToggleUncertain => self.toggle_uncertain(),
            Command::DeleteSelection => {
                let input = ToolInput {
                    pointer: self.pointer_in_image,
                    delete: true,
                    pick_radius_px: self.transform.map_or(5.0, |t| t.image_len(8.0)),
                    ..ToolInput::default()
                };
                let class = self
                    .current_class()
                    .map(|c| c.name.clone())
                    .unwrap_or_default();
                let ann = self.current_annotation().cloned();
                let effects = self.tools.handle(&input, ann.as_ref(), &class);
                for effect in effects {
                    self.apply_effect(effect);
                }
            }
            Command::ToggleDragLock => self.tools.drag_lock = !self.tools.drag_lock,
            Command::MarkDone => {
                self.apply_edit(&Edit::SetStatus(crate::dataset::FrameStatus::Done));
            }
            Command::CopyFromPrevious => self.copy_from_previous(),
            Command::AcceptProposals => self.accept_proposals(None),
            Command::DropProposals => self.proposals = None,
            Command::View(mode) => self.mode = mode,
            Command::ToggleOverlay => self.overlay.enabled = !self.overlay.enabled,
            Command::RunModelOnFrame => self.run_model_on_frame(),
            Command::RunModelOnSequence => self.run_model_on_sequence(),
            Command::LoadModel => self.load_model(),
            Command::UseBuiltinModel => self.use_builtin_model(),
            Command::TrainModel => self.open_train_dialog(),
            Command::ModelsOfDataset => self.open_models_window(),
            Command::NextUnsure => self.go_to_next_unsure(),
            Command::ToggleReview => self.toggle_review(),
            Command::ToggleGallery => self.toggle_gallery(),
            Command::FoldReviewPanel => self.review.folded = !self.review.folded,
            Command::NextReviewMap => self.next_review_map(),
            Command::OpenPredictions => self.open_predictions(),
            Command::BestCutOff => self.best_f1_cut_off(),
            Command::NextError => self.walk_errors(true),
            Command::PreviousError => self.walk_errors(false),
            Command::AcceptPrediction => self.accept_prediction(),
            Command::AcceptPredictionsOnFrame => self.accept_predictions_on_frame(),
            Command::PredictionsAsProposals => self.predictions_as_proposals(),
            Command::TogglePredictions => self.model.show = !self.model.show,
            Command::ZoomFit => self.view.fit = true,
            Command::ZoomOneToOne => self.view.one_to_one(ctx.pixels_per_point()),
            Command::ZoomIn | Command::ZoomOut => {
                if let (Some(t), Some(tex)) = (self.transform, &self.texture) {
                    let factor = if command == Command::ZoomIn {
                        1.5
                    } else {
                        1.0 / 1.5
                    };
                    let size = (tex.image.width, tex.image.height);
                    self.view.zoom_about(
                        factor,
                        t.canvas_in_ui.center(),
                        &t,
                        size,
                        ctx.pixels_per_point(),
                    );
                }
            }
            Command::ToggleMaps
            | Command::OpenMapA
            | Command::OpenMapB
            | Command::BuildMapFromAnnotations
            | Command::BuildMapFromPredictions => self.run_map_command(command),
            Command::ShowHelp => self.help_open = !self.help_open,
            // Closing runs `eframe::App::on_exit`, which writes every pending edit.
            Command::Quit => ctx.send_viewport_cmd(egui::ViewportCommand::Close),
        }
    }

    /// Opens a native dialog in a job; the path it gives goes where `purpose` says.
    pub(super) fn pick_path(&mut self, purpose: PickFor, folder: bool, title: &str) {
        if self.jobs.is_running(JobKey::FileDialog) {
            return;
        }
        let title = title.to_owned();
        let job = self.jobs.spawn(
            JobKey::FileDialog,
            "File dialog",
            move |_| {
                let dialog = rfd::FileDialog::new().set_title(title);
                if folder {
                    dialog.pick_folder()
                } else {
                    dialog.pick_file()
                }
            },
            move |outcome| Finished::Picked { purpose, outcome }.into(),
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// Save as…: writes the dataset as held now into the typed folder, in a job.
    fn save_as(&mut self) {
        let target = self.inputs.save_as.trim().to_owned();
        let Some(doc) = &self.doc else { return };
        if target.is_empty() {
            self.message(
                Level::Info,
                "Type the folder to write the dataset into in the field next to Save as…".into(),
            );
            return;
        }
        if self.jobs.is_running(JobKey::SaveAs) {
            self.message(Level::Info, "Save as… is already running".into());
            return;
        }
        let snapshot = doc.snapshot();
        let target = PathBuf::from(target);
        let job = self.jobs.spawn(
            JobKey::SaveAs,
            "Save as",
            move |progress| {
                super::convert::save_as(&snapshot, &target, progress).map(|n| (n, target))
            },
            |outcome| Finished::SavedAs(outcome.and_then(|r| r)).into(),
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// The plants selected now, kept to those the frame still has.
    pub(super) fn keep_selection(&mut self, ids: &BTreeSet<u64>) {
        self.tools.selection.retain(|id| ids.contains(id));
    }
}
