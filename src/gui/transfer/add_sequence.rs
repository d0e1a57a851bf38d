//! The "Add sequence…" dialog: a camera's RGB and NIR folders (or one folder of RGBN images) into
//! the open dataset. The pairing is planned and shown first ([`crate::ingest::plan_sequence`]:
//! pairs, the images that found no partner, the frame sizes; nothing written), then Add writes it
//! ([`crate::ingest::add_sequence`]); both run in background jobs. The new sequence's first frame
//! is shown when done.

use std::path::{Path, PathBuf};

use crate::annotate::{Document, Rescan};
use crate::ingest::{
    AddedSequence, FrameSource, SequencePlan, SequenceRequest, Transfer, add_sequence,
    parse_channel_map, plan_sequence,
};

use super::super::actions::{Action, JobKey};
use super::super::app::Workbench;
use super::super::messages::{Level, count};
use super::new_dataset::{field_ui, path_ui};
use super::{OwnImagesStep, PathField, PickFor, TransferDone, dialog_origin, outcome_ui};

/// Where the frames come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceKind {
    /// An RGB folder and a NIR folder, paired by name.
    Separate,
    /// One folder of images holding RGB and NIR.
    Combined,
}

/// What the dialog's job gives back.
pub enum SequenceJob {
    Planned(Result<SequencePlan, String>),
    /// The sequence written, and the dataset read again with its frames.
    Added(Result<(AddedSequence, Rescan), String>),
}

/// State of the "Add sequence…" dialog; the fields hold what the user typed.
pub struct AddSequenceDialog {
    pub open: bool,
    /// `A-W4`.
    pub id: String,
    pub kind: SourceKind,
    pub rgb: String,
    pub nir: String,
    pub rgbn: String,
    /// The channel map of RGBN images (`nir,r,g`); empty: `r,g,b,nir`.
    pub channels: String,
    /// Empty: from the id.
    pub weeks: String,
    pub date: String,
    /// A poses CSV to copy into the sequence; may be empty.
    pub poses: String,
    pub transfer: Transfer,
    /// The last pairing planned; Add writes it while the fields still ask for it.
    pub plan: Option<SequencePlan>,
    pub outcome: Option<(Level, String)>,
}

impl Default for AddSequenceDialog {
    fn default() -> Self {
        Self {
            open: false,
            id: String::new(),
            kind: SourceKind::Separate,
            rgb: String::new(),
            nir: String::new(),
            rgbn: String::new(),
            channels: String::new(),
            weeks: String::new(),
            date: String::new(),
            poses: String::new(),
            transfer: Transfer::Auto,
            plan: None,
            outcome: None,
        }
    }
}

/// A typed path, or `None` when the field is empty.
fn typed_path(text: &str) -> Option<PathBuf> {
    Some(text.trim())
        .filter(|t| !t.is_empty())
        .map(PathBuf::from)
}

impl AddSequenceDialog {
    /// The request the fields describe; the error says which field is wrong.
    pub fn request(&self) -> Result<SequenceRequest, String> {
        let id = self.id.trim();
        if id.is_empty() {
            return Err("Type the sequence id first, like A-W4".to_owned());
        }
        let folder = |text: &str, what: &str| {
            typed_path(text).ok_or_else(|| format!("Type or choose the {what} folder first"))
        };
        let source = match self.kind {
            SourceKind::Separate => FrameSource::Separate {
                rgb: folder(&self.rgb, "RGB")?,
                nir: folder(&self.nir, "NIR")?,
            },
            SourceKind::Combined => FrameSource::Combined {
                dir: folder(&self.rgbn, "RGBN")?,
                channels: if self.channels.trim().is_empty() {
                    None
                } else {
                    let map = parse_channel_map(&self.channels)
                        .map_err(|e| format!("Channels: {e}").replace("--channels ", ""))?;
                    Some(map)
                },
            },
        };
        let weeks = match self.weeks.trim() {
            "" => None,
            text => Some(text.parse::<u32>().map_err(|_| {
                format!("Weeks: {text:?} is not a whole number of weeks (empty: from the id)")
            })?),
        };
        Ok(SequenceRequest {
            id: id.to_owned(),
            weeks,
            date: Some(self.date.trim().to_owned()).filter(|d| !d.is_empty()),
            poses: typed_path(&self.poses),
            source,
            transfer: self.transfer,
            // The plan the dialog shows is the one Add writes, so it decodes every file.
            headers_only: false,
        })
    }

    /// The plan, while the fields still ask for what it planned.
    pub fn current_plan(&self) -> Option<&SequencePlan> {
        let plan = self.plan.as_ref()?;
        (self.request().ok().as_ref() == Some(&plan.request)).then_some(plan)
    }
}

impl Workbench {
    /// Opens the "Add sequence…" dialog for the open dataset.
    pub(in crate::gui) fn open_add_sequence(&mut self) {
        let Some(doc) = &self.doc else {
            self.message(
                Level::Info,
                "Open a dataset first, or make one with New dataset…".into(),
            );
            return;
        };
        if let Some(reason) = &doc.read_only {
            let text = format!("Cannot add a sequence: {reason}");
            self.message(Level::Error, text);
            return;
        }
        self.add_sequence.open = true;
    }

    pub fn add_sequence_dialog(&self) -> &AddSequenceDialog {
        &self.add_sequence
    }

    pub fn add_sequence_dialog_mut(&mut self) -> &mut AddSequenceDialog {
        &mut self.add_sequence
    }

    /// A path picked for one of the own-images dialogs goes into its field.
    pub(in crate::gui) fn own_images_picked(&mut self, field: PathField, path: &Path) {
        let text = path.display().to_string();
        let d = &mut self.add_sequence;
        match field {
            PathField::NewDatasetFolder => self.new_dataset.folder = text,
            PathField::Rgb => d.rgb = text,
            PathField::Nir => d.nir = text,
            PathField::Rgbn => d.rgbn = text,
            PathField::Poses => d.poses = text,
        }
    }

    /// Runs a step of the new dataset or add sequence dialog.
    pub(in crate::gui) fn own_images_step(&mut self, step: OwnImagesStep) {
        match step {
            OwnImagesStep::CreateDataset => self.create_new_dataset(),
            OwnImagesStep::PlanSequence => self.plan_new_sequence(),
            OwnImagesStep::AddSequence => self.add_planned_sequence(),
        }
    }

    /// Pairs and checks the folders in a job; nothing is written.
    fn plan_new_sequence(&mut self) {
        if self.jobs.is_running(JobKey::AddSequence) {
            return;
        }
        let Some(doc) = &self.doc else {
            self.add_sequence_outcome(Err("No dataset is open".into()));
            return;
        };
        let root = doc.dataset.root.clone();
        let request = match self.add_sequence.request() {
            Ok(r) => r,
            Err(e) => {
                self.add_sequence_outcome(Err(e));
                return;
            }
        };
        self.add_sequence.plan = None;
        self.start_sequence_job("Pair images", move || {
            SequenceJob::Planned(
                plan_sequence(&root, &request).map_err(|e| format!("Not paired: {e}")),
            )
        });
    }

    /// Writes the planned sequence in a job.
    fn add_planned_sequence(&mut self) {
        if self.jobs.is_running(JobKey::AddSequence) {
            return;
        }
        let Some(plan) = self.add_sequence.current_plan().cloned() else {
            let text = "Press Preview first: Add writes the pairing shown".to_owned();
            self.add_sequence_outcome(Err(text));
            return;
        };
        let known = match &self.doc {
            Some(doc) if doc.dataset.root == plan.dataset && doc.read_only.is_none() => {
                doc.frame_keys()
            }
            _ => {
                self.add_sequence.plan = None;
                let text = "Not added: the open dataset is not the one previewed (or is \
                            read-only); preview again"
                    .to_owned();
                self.add_sequence_outcome(Err(text));
                return;
            }
        };
        self.start_sequence_job("Add sequence", move || {
            let added = add_sequence(&plan).map_err(|e| format!("Not added: {e}"));
            // The document's new frames are read here too, off the UI thread.
            SequenceJob::Added(added.and_then(|added| {
                Rescan::read(&plan.dataset, &known)
                    .map(|rescan| (added, rescan))
                    .map_err(|e| format!("Added, but the dataset did not open again: {e}"))
            }))
        });
    }

    fn start_sequence_job(
        &mut self,
        name: &str,
        work: impl FnOnce() -> SequenceJob + Send + 'static,
    ) {
        let job = self.jobs.spawn(
            JobKey::AddSequence,
            name,
            move |_| work(),
            |outcome| Action::Transfer(TransferDone::AddSequence(outcome.map(Box::new))),
        );
        match job {
            Ok(()) => self.add_sequence.outcome = None,
            Err(e) => self.add_sequence_outcome(Err(e)),
        }
    }

    /// A finished pairing is shown; a written sequence joins the document and its first frame
    /// is shown.
    pub(super) fn sequence_job_done(&mut self, done: Result<SequenceJob, String>) {
        let outcome = match done {
            Err(died) => Err(died),
            Ok(SequenceJob::Planned(Err(e)) | SequenceJob::Added(Err(e))) => Err(e),
            Ok(SequenceJob::Planned(Ok(plan))) => {
                let text = format!(
                    "{} paired; nothing is written until Add",
                    count(plan.frames.len(), "frame", "frames")
                );
                self.add_sequence.plan = Some(plan);
                Ok(text)
            }
            Ok(SequenceJob::Added(Ok((added, rescan)))) => self.show_added_sequence(&added, rescan),
        };
        self.add_sequence_outcome(outcome);
    }

    /// The document takes in the new sequence, and its first frame goes on screen.
    fn show_added_sequence(
        &mut self,
        added: &AddedSequence,
        rescan: Rescan,
    ) -> Result<String, String> {
        let id = self
            .add_sequence
            .plan
            .take()
            .map(|p| p.request.id)
            .unwrap_or_default();
        let doc = self
            .doc
            .as_mut()
            .ok_or_else(|| format!("Added, but no dataset is open: {}", added.dir.display()))?;
        if doc.dataset.root != rescan.root() {
            return Err(format!(
                "Added to {}, which is no longer open",
                rescan.root().display()
            ));
        }
        doc.take_rescan(rescan);
        let index = doc.dataset.sequences.iter().position(|s| s.id() == id);
        if let Some(index) = index {
            self.go_to(index, 0);
        }
        let how: Vec<String> = added
            .transfers()
            .into_iter()
            .map(|(n, what)| format!("{} {what}", count(n, "file", "files")))
            .collect();
        self.add_sequence.open = false;
        self.add_sequence.id.clear();
        Ok(format!(
            "Added sequence {id} with {} ({}): {}",
            count(added.frames, "frame", "frames"),
            how.join(", "),
            added.dir.display()
        ))
    }

    fn add_sequence_outcome(&mut self, result: Result<String, String>) {
        let outcome = match result {
            Ok(text) => (Level::Info, text),
            Err(text) => (Level::Error, text),
        };
        self.message(outcome.0, outcome.1.clone());
        self.add_sequence.outcome = Some(outcome);
    }
}

/// The pairing as the dialog lists it: sizes, then every image left out, then the notes.
fn plan_ui(ui: &mut egui::Ui, plan: &SequencePlan) {
    let sizes = plan
        .sizes()
        .iter()
        .map(|(w, h, n)| format!("{w}×{h} ({n})"))
        .collect::<Vec<_>>()
        .join(", ");
    ui.label(format!(
        "{} for {}; frame sizes {sizes}",
        count(plan.frames.len(), "pair", "pairs"),
        plan.request.id
    ));
    let left_out = plan.rgb_only.len() + plan.nir_only.len();
    if left_out == 0 && plan.notes.is_empty() {
        ui.label("Every image found its partner");
        return;
    }
    if left_out > 0 {
        ui.label(format!(
            "Left out, no partner: {}",
            count(left_out, "image", "images")
        ));
    }
    egui::ScrollArea::vertical()
        .id_salt("pairing leftovers")
        .max_height(140.0)
        .show(ui, |ui| {
            for (what, files) in [
                ("RGB without NIR", &plan.rgb_only),
                ("NIR without RGB", &plan.nir_only),
            ] {
                for file in files {
                    ui.label(format!("{what}: {}", file.display()));
                }
            }
            for note in &plan.notes {
                ui.label(format!("Note: {note}"));
            }
        });
}

pub(super) fn ui(
    dialog: &mut AddSequenceDialog,
    doc: Option<&Document>,
    running: bool,
    ui: &mut egui::Ui,
    out: &mut Vec<Action>,
) {
    let mut open = dialog.open;
    let mut step = None;
    let mut pick = None;
    let dataset = doc.map(|d| format!("Into {} ({})", d.name(), d.dataset.root.display()));
    egui::Window::new("Add sequence")
        .id(egui::Id::unique("add sequence"))
        .open(&mut open)
        .default_pos(dialog_origin(ui))
        .collapsible(false)
        .default_width(520.0)
        .show(ui.ctx(), |ui| {
            if let Some(dataset) = &dataset {
                ui.label(dataset.as_str());
            }
            let d = &mut *dialog;
            field_ui(ui, "Sequence id", &mut d.id, "A-W4", 120.0);
            ui.horizontal(|ui| {
                ui.radio_value(&mut d.kind, SourceKind::Separate, "RGB and NIR folders");
                ui.radio_value(&mut d.kind, SourceKind::Combined, "One RGBN folder");
            });
            let button = "Folder…";
            match d.kind {
                SourceKind::Separate => {
                    if path_ui(ui, "RGB folder", &mut d.rgb, "colour images", button) {
                        pick = Some((PathField::Rgb, true));
                    }
                    if path_ui(ui, "NIR folder", &mut d.nir, "paired by name", button) {
                        pick = Some((PathField::Nir, true));
                    }
                }
                SourceKind::Combined => {
                    if path_ui(ui, "RGBN folder", &mut d.rgbn, "4-channel images", button) {
                        pick = Some((PathField::Rgbn, true));
                    }
                    field_ui(
                        ui,
                        "Channels",
                        &mut d.channels,
                        "r,g,b,nir (false colour: nir,r,g)",
                        200.0,
                    );
                }
            }
            ui.horizontal(|ui| {
                field_ui(ui, "Weeks", &mut d.weeks, "from the id", 70.0);
                field_ui(ui, "Date", &mut d.date, "2016-05-12", 100.0);
            });
            if path_ui(ui, "Poses", &mut d.poses, "optional poses.csv", "File…") {
                pick = Some((PathField::Poses, false));
            }
            ui.horizontal(|ui| {
                ui.radio_value(&mut d.transfer, Transfer::Auto, "Link, else copy")
                    .on_hover_text(
                        "Hard links where the file system allows, else symbolic links, else copies",
                    );
                ui.radio_value(&mut d.transfer, Transfer::Link, "Link only");
                ui.radio_value(&mut d.transfer, Transfer::Copy, "Copy");
            });
            let current = d.current_plan().is_some();
            ui.horizontal(|ui| {
                if ui
                    .add_enabled(!running, egui::Button::new("Preview"))
                    .clicked()
                {
                    step = Some(OwnImagesStep::PlanSequence);
                }
                let add = ui
                    .add_enabled(!running && current, egui::Button::new("Add"))
                    .on_disabled_hover_text("Preview the pairing first");
                if add.clicked() {
                    step = Some(OwnImagesStep::AddSequence);
                }
                if running {
                    ui.spinner();
                }
            });
            match (&d.plan, current) {
                (Some(plan), true) => plan_ui(ui, plan),
                (Some(_), false) => {
                    ui.label("The fields changed since the preview: preview again");
                }
                (None, _) => {}
            }
            outcome_ui(ui, d.outcome.as_ref());
        });
    dialog.open = open;
    if let Some((field, folder)) = pick {
        out.push(Action::PickPath {
            purpose: PickFor::OwnImages(field),
            folder,
            title: "Images of the new sequence".into(),
        });
    }
    if let Some(step) = step {
        out.push(Action::OwnImages(step));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fields_become_a_request_or_name_the_wrong_field() {
        let mut d = AddSequenceDialog::default();
        assert!(d.request().unwrap_err().contains("sequence id"));
        d.id = "A-W4".into();
        assert!(d.request().unwrap_err().contains("RGB folder"));
        d.rgb = "cam/RGB".into();
        d.nir = "cam/NIR".into();
        let request = d.request().unwrap();
        assert_eq!(request.weeks, None);
        assert!(matches!(request.source, FrameSource::Separate { .. }));
        d.weeks = "four".into();
        assert!(d.request().unwrap_err().starts_with("Weeks"));
        d.weeks = "4".into();
        d.kind = SourceKind::Combined;
        d.rgbn = "cam/RGBN".into();
        d.channels = "nir,r,q".into();
        let error = d.request().unwrap_err();
        assert!(
            error.starts_with("Channels") && !error.contains("--"),
            "{error}"
        );
        d.channels = "nir,r,g".into();
        assert_eq!(d.request().unwrap().weeks, Some(4));
    }
}
