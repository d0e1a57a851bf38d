//! The "Import…" / "Export…" dialog: annotations to and from LabelMe, COCO and CVAT 1.1. The
//! files are read and checked (or written) in a background job; an import is then put into the
//! frames through the editing service, one undo step per frame. A strict import refuses
//! everything at the first shape it cannot take; otherwise those shapes are left out and listed
//! in the dialog (file, shape, label, reason), and self-intersecting polygons can be repaired.

use std::path::{Path, PathBuf};

use crate::annotate::{FrameKey, Snapshot};
use crate::dataset::{Frame, FrameStatus, Sequence};
use crate::interop::{
    ImportOptions, InteropError, InteropFormat, Prepared, PreparedFrame, ShapeNote, collect_with,
    prepare_import_with, read_annotations_with, write_sequences,
};

use super::super::actions::{Action, JobKey};
use super::super::app::Workbench;
use super::super::messages::{Level, count};
use super::{PickFor, TransferDone, dialog_origin, outcome_ui};

/// Import or export of annotations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InterchangeMode {
    Import,
    Export,
}

/// State of the "Import…" / "Export…" dialog.
pub struct InterchangeDialog {
    pub open: bool,
    pub mode: InterchangeMode,
    pub format: InteropFormat,
    pub path: String,
    /// Import: the sequence the files belong to (empty: from the files or their folders).
    pub sequence: String,
    /// Import: replace frames that already have plants or a status.
    pub overwrite: bool,
    /// Import: refuse the whole import at the first shape that cannot be imported.
    pub strict: bool,
    /// Import: replace a self-intersecting polygon by its largest simple loop.
    pub repair_polygons: bool,
    /// The shapes the last import left out, and those it changed on the way in.
    pub left_out: Vec<ShapeNote>,
    pub changed: Vec<ShapeNote>,
    pub outcome: Option<(Level, String)>,
}

impl Default for InterchangeDialog {
    fn default() -> Self {
        Self {
            open: false,
            mode: InterchangeMode::Import,
            format: InteropFormat::Labelme,
            path: String::new(),
            sequence: String::new(),
            overwrite: false,
            strict: true,
            repair_polygons: false,
            left_out: Vec::new(),
            changed: Vec::new(),
            outcome: None,
        }
    }
}

impl Workbench {
    pub(in crate::gui) fn open_interchange(&mut self, mode: InterchangeMode) {
        if self.doc.is_none() {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        }
        let d = &mut self.interchange;
        if d.mode != mode {
            d.path.clear();
            d.outcome = None;
        }
        d.mode = mode;
        d.open = true;
    }

    pub fn interchange(&self) -> &InterchangeDialog {
        &self.interchange
    }

    pub fn interchange_mut(&mut self) -> &mut InterchangeDialog {
        &mut self.interchange
    }

    /// Starts the dialog's import or export in a job.
    pub fn run_interchange(&mut self) {
        let path = PathBuf::from(self.interchange.path.trim());
        if self.interchange.path.trim().is_empty() {
            self.interchange_outcome(Err("Choose a file or folder first".to_owned()));
            return;
        }
        if self.jobs.is_running(JobKey::Interchange) {
            return;
        }
        let Some(doc) = &self.doc else { return };
        let d = &self.interchange;
        let (format, overwrite, mode) = (d.format, d.overwrite, d.mode);
        let options = ImportOptions {
            strict: d.strict,
            repair_polygons: d.repair_polygons,
            ..ImportOptions::default()
        };
        let sequence = Some(d.sequence.trim().to_owned()).filter(|s| !s.is_empty());
        if mode == InterchangeMode::Import
            && let Some(reason) = &doc.read_only
        {
            let text = format!("Not imported: {reason}");
            self.interchange_outcome(Err(text));
            return;
        }
        let snapshot = doc.snapshot();
        let finish = |outcome| Action::Transfer(TransferDone::Interchange(outcome));
        let job = match mode {
            InterchangeMode::Export => self.jobs.spawn(
                JobKey::Interchange,
                "Export annotations",
                move |_| Transfer::Exported(export_annotations(&snapshot, format, &path)),
                finish,
            ),
            InterchangeMode::Import => self.jobs.spawn(
                JobKey::Interchange,
                "Import annotations",
                move |_| {
                    let read = Read {
                        format,
                        overwrite,
                        sequence: sequence.as_deref(),
                        options: &options,
                    };
                    let prepared = prepare(&snapshot, &read, &path);
                    Transfer::Read {
                        input: path,
                        prepared,
                    }
                },
                finish,
            ),
        };
        match job {
            Ok(()) => {
                self.interchange.outcome = None;
                self.interchange.left_out.clear();
                self.interchange.changed.clear();
            }
            Err(e) => self.interchange_outcome(Err(e)),
        }
    }

    /// A finished import or export; an import's frames go into the editing service.
    pub(super) fn interchange_done(&mut self, done: Result<Transfer, String>) {
        let outcome = match done {
            Err(died) => Err(died),
            Ok(Transfer::Exported(result)) => result,
            Ok(Transfer::Read { input, prepared }) => {
                prepared.and_then(|prepared| self.import_prepared(prepared, &input))
            }
        };
        self.interchange_outcome(outcome);
    }

    fn interchange_outcome(&mut self, result: Result<String, String>) {
        let outcome = match result {
            Ok(text) => (Level::Info, text),
            Err(text) => (Level::Error, text),
        };
        self.message(outcome.0, outcome.1.clone());
        self.interchange.outcome = Some(outcome);
    }

    /// Keeps the list of what was left out or changed, and imports the rest.
    fn import_prepared(&mut self, prepared: Prepared, input: &Path) -> Result<String, String> {
        let left = prepared.left_out.len();
        self.interchange.left_out = prepared.left_out;
        self.interchange.changed = prepared.notes;
        if prepared.frames.is_empty() {
            return Err(format!(
                "Not imported: nothing in {} could be imported; {} left out (listed below)",
                input.display(),
                count(left, "shape or file", "shapes or files")
            ));
        }
        let text = self.import_frames(prepared.frames, input)?;
        Ok(match left {
            0 => text,
            _ => format!(
                "{text}; {} left out (listed below)",
                count(left, "shape or file", "shapes or files")
            ),
        })
    }

    /// Puts imported annotations into their frames, one undo step each; autosave writes them.
    fn import_frames(
        &mut self,
        prepared: Vec<PreparedFrame>,
        input: &Path,
    ) -> Result<String, String> {
        let doc = self.doc.as_mut().ok_or("no dataset is open")?;
        let (mut frames, mut plants) = (0, 0);
        for f in prepared {
            let key = FrameKey::new(&f.sequence, &f.frame);
            let n = f.annotation.plants.len();
            match doc.replace(&key, f.annotation) {
                Ok(true) => {
                    plants += n;
                    frames += 1;
                }
                Ok(false) => {}
                Err(e) => return Err(format!("Not imported into {key} and after: {e}")),
            }
        }
        self.tools.selection.clear();
        self.proposals = None;
        Ok(format!(
            "Imported {} into {} from {} (Ctrl+Z undoes a frame's import)",
            count(plants, "plant", "plants"),
            count(frames, "frame", "frames"),
            input.display()
        ))
    }
}

/// What an import or export job gives back.
pub enum Transfer {
    Exported(Result<String, String>),
    /// The files read and checked against the dataset, ready to go into their frames.
    Read {
        input: PathBuf,
        prepared: Result<Prepared, String>,
    },
}

/// How an import reads its files.
struct Read<'a> {
    format: InteropFormat,
    overwrite: bool,
    sequence: Option<&'a str>,
    options: &'a ImportOptions,
}

/// Writes every frame's annotation, as held, in `format` into `out`.
fn export_annotations(
    snapshot: &Snapshot,
    format: InteropFormat,
    out: &Path,
) -> Result<String, String> {
    let non_empty = out.exists()
        && std::fs::read_dir(out)
            .map_err(|e| format!("cannot read the folder: {e}: {}", out.display()))?
            .next()
            .is_some();
    if non_empty {
        return Err(format!(
            "Not exported: the folder is not empty, pick a new one: {}",
            out.display()
        ));
    }
    let load = |seq: &Sequence, frame: &Frame| {
        snapshot
            .held_annotation(seq, frame)
            .map_err(|message| InteropError::Parse {
                format: "stemmark",
                message,
                path: frame.annotation.clone(),
            })
    };
    let sequences =
        collect_with(&snapshot.dataset, &load).map_err(|e| format!("Not exported: {e}"))?;
    let files = write_sequences(
        &sequences,
        &snapshot.dataset.meta,
        format,
        out,
        crate::interop::coco::CocoOrigin::Centre,
    )
    .map_err(|e| format!("Not exported: {e}"))?;
    let frames: usize = sequences.iter().map(|s| s.frames.len()).sum();
    Ok(format!(
        "Exported {} as {} into {} ({})",
        count(frames, "frame", "frames"),
        format.label(),
        out.display(),
        count(files.len(), "file", "files")
    ))
}

/// Reads annotations and checks them against the dataset and the frames as held: a strict
/// import takes nothing unless every shape passes, otherwise what cannot be taken is left out
/// and listed; frames that already have annotations are only replaced when `overwrite` is set.
fn prepare(snapshot: &Snapshot, how: &Read<'_>, input: &Path) -> Result<Prepared, String> {
    let Read {
        format,
        overwrite,
        sequence,
        options,
    } = *how;
    let read = read_annotations_with(format, input, sequence, &snapshot.dataset.meta, options)
        .map_err(|e| format!("Not imported: {e}"))?;
    let mut prepared = prepare_import_with(
        &snapshot.dataset,
        &read.meta,
        read.sequences,
        input,
        options,
    )
    .map_err(|e| format!("Not imported: {e}"))?;
    let mut left_out = read.left_out;
    left_out.append(&mut prepared.left_out);
    prepared.left_out = left_out;
    let mut notes = read.notes;
    notes.append(&mut prepared.notes);
    prepared.notes = notes;
    if prepared.frames.is_empty() && prepared.left_out.is_empty() {
        return Err(format!(
            "Not imported: no {} annotations found in {}",
            format.label(),
            input.display()
        ));
    }
    let mut occupied = Vec::new();
    for f in &prepared.frames {
        let key = FrameKey::new(&f.sequence, &f.frame);
        match snapshot.annotation(&key) {
            Some(Err(e)) => {
                return Err(format!(
                    "Not imported: the annotation of {key} did not load, fix or remove it first: \
                     {e}"
                ));
            }
            Some(Ok(ann))
                if !ann.plants.is_empty()
                    || ann.status != FrameStatus::Unlabelled
                    || !ann.extra.is_empty() =>
            {
                occupied.push(key);
            }
            _ => {}
        }
    }
    if !overwrite && let Some(first) = occupied.first() {
        return Err(format!(
            "Not imported: {} frame(s) already have annotations (first: {first}); tick \
             \"Replace existing annotations\" to replace them",
            occupied.len()
        ));
    }
    Ok(prepared)
}

pub(super) fn ui(
    dialog: &mut InterchangeDialog,
    running: bool,
    ui: &mut egui::Ui,
    out: &mut Vec<Action>,
) {
    let mut open = dialog.open;
    let mut run = false;
    let mut pick: Option<bool> = None;
    let title = match dialog.mode {
        InterchangeMode::Import => "Import annotations",
        InterchangeMode::Export => "Export annotations",
    };
    egui::Window::new(title)
        .id(egui::Id::unique("interchange"))
        .open(&mut open)
        .default_pos(dialog_origin(ui))
        .collapsible(false)
        .default_width(480.0)
        .show(ui.ctx(), |ui| {
            let d = &mut *dialog;
            ui.horizontal(|ui| {
                ui.selectable_value(&mut d.mode, InterchangeMode::Import, "Import");
                ui.selectable_value(&mut d.mode, InterchangeMode::Export, "Export");
            });
            ui.horizontal(|ui| {
                ui.label("Format");
                for f in InteropFormat::ALL {
                    ui.radio_value(&mut d.format, f, f.label());
                }
            });
            let (what, hint) = match d.mode {
                InterchangeMode::Export => ("Output folder", "a new or empty folder"),
                InterchangeMode::Import => ("From", d.format.import_hint()),
            };
            ui.horizontal(|ui| {
                let label = ui.label(what);
                ui.add(
                    egui::TextEdit::singleline(&mut d.path)
                        .hint_text(hint)
                        .desired_width(300.0),
                )
                .labelled_by(label.id);
                if d.mode == InterchangeMode::Import && ui.button("File…").clicked() {
                    pick = Some(false);
                }
                if ui.button("Folder…").clicked() {
                    pick = Some(true);
                }
            });
            if d.mode == InterchangeMode::Import {
                ui.horizontal(|ui| {
                    let label = ui.label("Sequence");
                    ui.add(
                        egui::TextEdit::singleline(&mut d.sequence)
                            .hint_text("from the files")
                            .desired_width(120.0),
                    )
                    .labelled_by(label.id);
                });
                ui.checkbox(&mut d.overwrite, "Replace existing annotations");
                ui.checkbox(
                    &mut d.strict,
                    "Strict (refuse the whole import if any shape is left out)",
                );
                ui.checkbox(&mut d.repair_polygons, "Repair self-intersecting polygons")
                    .on_hover_text(
                        "Replace a self-intersecting outline by its largest simple loop and take \
                         the SEP from that",
                    );
            }
            let action = match d.mode {
                InterchangeMode::Import => "Import",
                InterchangeMode::Export => "Export",
            };
            ui.horizontal(|ui| {
                let button = egui::Button::new(format!("{action} now"));
                if ui.add_enabled(!running, button).clicked() {
                    run = true;
                }
                if running {
                    ui.spinner();
                }
            });
            outcome_ui(ui, d.outcome.as_ref());
            if d.mode == InterchangeMode::Import {
                notes_ui(ui, "Left out", &d.left_out);
                notes_ui(ui, "Changed on the way in", &d.changed);
            }
        });
    dialog.open = open;
    if let Some(folder) = pick {
        let title = match dialog.mode {
            InterchangeMode::Import => "Annotations to import",
            InterchangeMode::Export => "Folder to export the annotations into",
        };
        out.push(Action::PickPath {
            purpose: PickFor::Interchange,
            folder,
            title: title.into(),
        });
    }
    if run {
        out.push(Action::RunInterchange);
    }
}

/// A list of shapes (file, shape index, label, reason) under a heading, scrollable; only the
/// rows in view are drawn, so a list of thousands stays fast.
fn notes_ui(ui: &mut egui::Ui, heading: &str, notes: &[ShapeNote]) {
    if notes.is_empty() {
        return;
    }
    ui.separator();
    ui.label(format!("{heading} ({})", notes.len()));
    ui.small("File · shape (its index in the file) · label · reason");
    let row_height = ui.spacing().interact_size.y;
    egui::ScrollArea::both()
        .id_salt(heading)
        .max_height(160.0)
        .auto_shrink([false, true])
        .show_rows(ui, row_height, notes.len(), |ui, rows| {
            for note in rows.filter_map(|i| notes.get(i)) {
                ui.horizontal(|ui| {
                    ui.label(note.source.display().to_string());
                    let shape = note.shape.map_or_else(
                        || "whole file or frame".to_owned(),
                        |i| format!("shape {i}"),
                    );
                    ui.label(shape);
                    if !note.label.is_empty() {
                        ui.label(format!("{:?}", note.label));
                    }
                    ui.label(note.reason.as_str());
                });
            }
        });
}
