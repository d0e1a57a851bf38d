//! The transfer dialogs: "Export split…" (training data with the paper's augmentation, DESIGN
//! §4.5) and "Import…" / "Export…" (annotations as LabelMe, COCO or CVAT 1.1).
//!
//! Both work from the annotations in memory, so what leaves the workbench is what the user sees,
//! even in the second before autosave writes it; an import becomes one undoable step per frame
//! and reaches the disk through autosave like any other edit. The split export runs on a
//! background thread ([`crate::export::run_export`]) with a progress bar and a cancel button; a
//! cancelled export resumes when it is run again into the same folder.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Receiver};
use std::time::Instant;

use crate::annotate::FrameKey;
use crate::dataset::{Dataset, Frame, FrameAnnotation, FrameStatus, Sequence};
use crate::export::{
    AugmentParams, ExportError, ExportOptions, ExportPlan, ExportSummary, Format, InputDtype,
    Split, SplitSpec, plan_with, read_splits_file, run_export,
};
use crate::interop::{
    InteropError, InteropFormat, collect_with, prepare_import, read_annotations, write_sequences,
};

use super::app::{Level, Workbench};

/// What a picked path is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PickFor {
    Dataset,
    SplitOutput,
    Interchange,
    Model,
}

/// One split's line of the plan preview.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitPreview {
    pub split: Split,
    pub sequences: Vec<String>,
    pub frames: usize,
    pub samples: usize,
    pub bytes: u64,
}

/// What an export with the dialog's settings would write.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanPreview {
    pub splits: Vec<SplitPreview>,
    /// Frames left out because they are not done or reviewed.
    pub left_out: usize,
    pub samples: usize,
    pub bytes: u64,
}

impl PlanPreview {
    fn of(plan: &ExportPlan) -> Self {
        Self {
            splits: plan
                .splits
                .iter()
                .map(|s| SplitPreview {
                    split: s.split,
                    sequences: s.sequences.clone(),
                    frames: s.frames.len(),
                    samples: plan.sample_count(s.split),
                    bytes: plan.estimated_bytes(s.split),
                })
                .collect(),
            left_out: plan.left_out.len(),
            samples: plan.total_samples(),
            bytes: plan.total_estimated_bytes(),
        }
    }
}

/// Everything the preview depends on: recomputed only when this changes.
#[derive(Clone, Debug, PartialEq)]
struct PreviewKey {
    spec: SplitSpec,
    options: ExportOptions,
    statuses: Vec<Option<FrameStatus>>,
}

/// An export running on a background thread.
pub struct ExportJob {
    pub out: PathBuf,
    pub total: usize,
    pub done: Arc<AtomicUsize>,
    pub cancel: Arc<AtomicBool>,
    pub started: Instant,
    result: Receiver<Result<ExportSummary, String>>,
}

impl ExportJob {
    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            return 1.0;
        }
        self.done.load(Ordering::Relaxed) as f32 / self.total as f32
    }
}

impl Drop for ExportJob {
    /// Closing the window stops the export after the samples in flight; it resumes on a rerun.
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

/// State of the "Export split…" dialog.
#[derive(Default)]
pub struct SplitDialog {
    pub open: bool,
    /// The dataset the assignment belongs to.
    root: Option<PathBuf>,
    /// Every sequence of the dataset, in order, with its split (`None`: not exported).
    pub assignment: Vec<(String, Option<Split>)>,
    pub options: ExportOptions,
    pub out: String,
    preview: Option<(PreviewKey, Result<PlanPreview, String>)>,
    pub job: Option<ExportJob>,
    /// The outcome of the last run.
    pub outcome: Option<(Level, String)>,
}

impl SplitDialog {
    /// The splits as an export takes them (splits without a sequence are left out).
    pub fn spec(&self) -> SplitSpec {
        let list = |split: Split| {
            let names: Vec<String> = self
                .assignment
                .iter()
                .filter(|(_, s)| *s == Some(split))
                .map(|(n, _)| n.clone())
                .collect();
            (!names.is_empty()).then_some(names)
        };
        SplitSpec::new(list(Split::Train), list(Split::Val), list(Split::Test))
    }

    /// The preview of the current settings, once computed.
    pub fn preview(&self) -> Option<&Result<PlanPreview, String>> {
        self.preview.as_ref().map(|(_, p)| p)
    }

    pub fn is_running(&self) -> bool {
        self.job.is_some()
    }

    /// Sets up the dialog for `dataset` (once per dataset): splits from `splits.json` when the
    /// dataset has one, the dataset's σ, and an output folder next to the dataset.
    fn prepare(&mut self, dataset: &Dataset) {
        if self.root.as_deref() == Some(dataset.root.as_path()) {
            return;
        }
        self.root = Some(dataset.root.clone());
        self.preview = None;
        self.outcome = None;
        let path = dataset.root.join("splits.json");
        let from_file = if path.is_file() {
            match read_splits_file(&dataset.root) {
                Ok(spec) => {
                    let unknown: Vec<&str> = spec
                        .splits
                        .iter()
                        .flat_map(|(_, names)| names.iter())
                        .filter(|n| dataset.sequence(n).is_none())
                        .map(String::as_str)
                        .collect();
                    if !unknown.is_empty() {
                        self.outcome = Some((
                            Level::Warning,
                            format!(
                                "splits.json names sequences the dataset does not have ({}), left \
                                 out: {}",
                                unknown.join(", "),
                                path.display()
                            ),
                        ));
                    }
                    Some(spec)
                }
                Err(e) => {
                    self.outcome = Some((Level::Warning, e.to_string()));
                    None
                }
            }
        } else {
            None
        };
        self.assignment = dataset
            .sequences
            .iter()
            .map(|seq| {
                let split = from_file.as_ref().and_then(|spec| {
                    spec.splits.iter().find_map(|(split, names)| {
                        names
                            .iter()
                            .any(|n| crate::dataset::sequence_ids_match(n, seq.id()))
                            .then_some(*split)
                    })
                });
                (seq.id().to_owned(), split)
            })
            .collect();
        self.options = ExportOptions {
            augment: AugmentParams {
                sigma_px: dataset.meta.default_sigma_px,
                ..AugmentParams::default()
            },
            ..ExportOptions::default()
        };
        let parent = dataset.root.parent().unwrap_or(&dataset.root);
        let name = crate::dataset::load::folder_name(&dataset.root);
        self.out = parent.join(format!("{name}-export")).display().to_string();
    }
}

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
            outcome: None,
        }
    }
}

/// The name of a format in the dialog.
pub fn format_label(format: InteropFormat) -> &'static str {
    match format {
        InteropFormat::Labelme => "LabelMe JSON",
        InteropFormat::Coco => "COCO JSON",
        InteropFormat::Cvat => "CVAT for images 1.1 XML",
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
    // ---- Export split ----

    /// Opens the "Export split…" dialog for the open dataset.
    pub(super) fn open_split_dialog(&mut self) {
        let Some(doc) = &self.doc else {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        };
        self.split_dialog.prepare(&doc.dataset);
        self.split_dialog.open = true;
    }

    /// The "Export split…" dialog's state (the tests read and set it as the widgets do).
    pub fn split_dialog(&self) -> &SplitDialog {
        &self.split_dialog
    }

    pub fn split_dialog_mut(&mut self) -> &mut SplitDialog {
        &mut self.split_dialog
    }

    /// Plans the dialog's export from the annotations in memory.
    fn plan_split_export(&self) -> Result<ExportPlan, String> {
        let doc = self.doc.as_ref().ok_or("no dataset is open")?;
        let load = |seq: &Sequence, frame: &Frame| {
            doc.held_annotation(seq, frame)
                .map_err(ExportError::InvalidParams)
        };
        plan_with(
            &doc.dataset,
            &self.split_dialog.spec(),
            &self.split_dialog.options,
            &load,
        )
        .map_err(|e| e.to_string())
    }

    /// Recomputes the preview when the splits, the options or a frame's status changed.
    pub(super) fn refresh_split_preview(&mut self) {
        let Some(doc) = &self.doc else { return };
        let statuses = doc
            .dataset
            .sequences
            .iter()
            .flat_map(|s| s.frames.iter().map(move |f| FrameKey::new(s.id(), &f.name)))
            .map(|k| doc.status(&k))
            .collect();
        let key = PreviewKey {
            spec: self.split_dialog.spec(),
            options: self.split_dialog.options.clone(),
            statuses,
        };
        if self
            .split_dialog
            .preview
            .as_ref()
            .is_some_and(|(k, _)| *k == key)
        {
            return;
        }
        let preview = if key.spec.splits.is_empty() {
            Err("Put at least one sequence into Train, Val or Test".to_owned())
        } else {
            self.plan_split_export().map(|p| PlanPreview::of(&p))
        };
        self.split_dialog.preview = Some((key, preview));
    }

    /// Starts the export on a background thread.
    pub fn start_split_export(&mut self) {
        if self.split_dialog.job.is_some() {
            return;
        }
        let out = self.split_dialog.out.trim().to_owned();
        if out.is_empty() {
            self.split_dialog.outcome =
                Some((Level::Error, "Choose the output folder first".into()));
            return;
        }
        let plan = match self.plan_split_export() {
            Ok(plan) => plan,
            Err(e) => {
                self.split_dialog.outcome = Some((Level::Error, format!("Not exported: {e}")));
                return;
            }
        };
        let out = PathBuf::from(out);
        let total = plan.total_samples();
        let done = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let (thread_done, thread_cancel, thread_out) =
            (Arc::clone(&done), Arc::clone(&cancel), out.clone());
        let repaint = self.repaint.clone();
        let spawned = std::thread::Builder::new()
            .name("stemmark-export".to_owned())
            .spawn(move || {
                let progress = |n: usize, _total: usize| {
                    thread_done.fetch_max(n, Ordering::Relaxed);
                    repaint.request();
                };
                let result = run_export(&plan, &thread_out, &progress, &thread_cancel)
                    .map_err(|e| e.to_string());
                let _ = tx.send(result);
                repaint.request();
            });
        match spawned {
            Ok(_) => {
                self.split_dialog.outcome = None;
                self.split_dialog.job = Some(ExportJob {
                    out,
                    total,
                    done,
                    cancel,
                    started: Instant::now(),
                    result: rx,
                });
            }
            Err(e) => {
                self.split_dialog.outcome =
                    Some((Level::Error, format!("cannot start the export thread: {e}")));
            }
        }
    }

    /// Asks the running export to stop after the samples in flight.
    pub fn cancel_split_export(&mut self) {
        if let Some(job) = &self.split_dialog.job {
            job.cancel.store(true, Ordering::Relaxed);
        }
    }

    /// Collects the result of a finished export.
    pub(super) fn poll_split_export(&mut self) {
        let Some(job) = &self.split_dialog.job else {
            return;
        };
        let result = match job.result.try_recv() {
            Ok(result) => result,
            Err(mpsc::TryRecvError::Empty) => return,
            Err(mpsc::TryRecvError::Disconnected) => Err(format!(
                "the export into {} stopped unexpectedly (its thread ended without a result); \
                 run it again to complete it",
                job.out.display()
            )),
        };
        let out = job.out.display().to_string();
        let seconds = job.started.elapsed().as_secs_f64();
        self.split_dialog.job = None;
        let (level, text) = match result {
            Ok(summary) => (
                Level::Info,
                format!(
                    "Exported {} samples into {out} in {seconds:.0} s ({} written now, {} already there)",
                    summary.total, summary.written, summary.skipped
                ),
            ),
            Err(e) => (Level::Warning, e),
        };
        self.message(level, text.clone());
        self.split_dialog.outcome = Some((level, text));
    }

    /// Writes the dialog's splits into `<dataset>/splits.json` (read by `stemmark export
    /// --from-splits` and by this dialog next time).
    fn save_splits_file(&mut self) {
        let Some(doc) = &self.doc else { return };
        let path = doc.dataset.root.join("splits.json");
        if let Some(reason) = &doc.read_only {
            self.split_dialog.outcome = Some((Level::Error, format!("Not saved: {reason}")));
            return;
        }
        if path.is_file()
            && let Err(e) = read_splits_file(&doc.dataset.root)
        {
            self.split_dialog.outcome = Some((
                Level::Error,
                format!("Not saved, the file there does not read and is kept as it is: {e}"),
            ));
            return;
        }
        // Splits without a sequence are left out: an empty list would be an empty split.
        let value: serde_json::Map<String, serde_json::Value> = self
            .split_dialog
            .spec()
            .splits
            .into_iter()
            .map(|(split, names)| (split.name().to_owned(), names.into()))
            .collect();
        let outcome = match crate::dataset::io::write_json_atomic(&path, &value) {
            Ok(()) => (
                Level::Info,
                format!("Saved the splits into {}", path.display()),
            ),
            Err(e) => (
                Level::Error,
                format!("cannot save the splits: {e}: {}", path.display()),
            ),
        };
        self.split_dialog.outcome = Some(outcome);
    }

    // ---- Import / export of annotations ----

    pub(super) fn open_interchange(&mut self, mode: InterchangeMode) {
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

    /// Runs the dialog's import or export now.
    pub fn run_interchange(&mut self) {
        let path = PathBuf::from(self.interchange.path.trim());
        let result = if self.interchange.path.trim().is_empty() {
            Err("Choose a file or folder first".to_owned())
        } else {
            match self.interchange.mode {
                InterchangeMode::Export => self.export_annotations(&path),
                InterchangeMode::Import => self.import_annotations(&path),
            }
        };
        let outcome = match result {
            Ok(text) => (Level::Info, text),
            Err(text) => (Level::Error, text),
        };
        self.message(outcome.0, outcome.1.clone());
        self.interchange.outcome = Some(outcome);
    }

    /// Writes every frame's annotation, as held in memory, in the chosen format into `out`.
    fn export_annotations(&self, out: &Path) -> Result<String, String> {
        let doc = self.doc.as_ref().ok_or("no dataset is open")?;
        let format = self.interchange.format;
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
            doc.held_annotation(seq, frame)
                .map_err(|message| InteropError::Parse {
                    format: "stemmark",
                    message,
                    path: frame.annotation.clone(),
                })
        };
        let sequences =
            collect_with(&doc.dataset, &load).map_err(|e| format!("Not exported: {e}"))?;
        let files = write_sequences(&sequences, &doc.dataset.meta, format, out)
            .map_err(|e| format!("Not exported: {e}"))?;
        let frames: usize = sequences.iter().map(|s| s.frames.len()).sum();
        Ok(format!(
            "Exported {frames} frames as {} into {} ({} file{})",
            format_label(format),
            out.display(),
            files.len(),
            if files.len() == 1 { "" } else { "s" }
        ))
    }

    /// Reads annotations in the chosen format and puts them into the matching frames, one undo
    /// step per frame; autosave writes them. Nothing changes unless every file passes.
    fn import_annotations(&mut self, input: &Path) -> Result<String, String> {
        let d = &self.interchange;
        let (format, overwrite) = (d.format, d.overwrite);
        let sequence = Some(d.sequence.trim()).filter(|s| !s.is_empty());
        let doc = self.doc.as_mut().ok_or("no dataset is open")?;
        if let Some(reason) = &doc.read_only {
            return Err(format!("Not imported: {reason}"));
        }
        let read = read_annotations(format, input, sequence, &doc.dataset.meta)
            .map_err(|e| format!("Not imported: {e}"))?;
        let prepared =
            prepare_import(&doc.dataset, &read, input).map_err(|e| format!("Not imported: {e}"))?;
        if prepared.is_empty() {
            return Err(format!(
                "Not imported: no {} annotations found in {}",
                format_label(format),
                input.display()
            ));
        }
        let mut occupied = Vec::new();
        for f in &prepared {
            let key = FrameKey::new(&f.sequence, &f.frame);
            match doc.annotations.get(&key) {
                Some(Err(e)) => {
                    return Err(format!(
                        "Not imported: the annotation of {key} did not load, fix or remove it \
                         first: {e}"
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
        let (mut frames, mut plants) = (0, 0);
        for f in prepared {
            let key = FrameKey::new(&f.sequence, &f.frame);
            let before = match doc.annotations.get(&key) {
                Some(Ok(ann)) => ann.clone(),
                _ => FrameAnnotation::new(f.image),
            };
            if before == f.annotation {
                continue;
            }
            plants += f.annotation.plants.len();
            frames += 1;
            doc.session.history(&key).record(before);
            if let Some(autosave) = &doc.autosave {
                autosave.save(&key, &f.annotation);
            }
            doc.unsaved.insert(key.clone());
            doc.annotations.insert(key, Ok(f.annotation));
        }
        self.tools.selection.clear();
        self.proposals = None;
        Ok(format!(
            "Imported {plants} plants into {frames} frames from {} (Ctrl+Z undoes a frame's import)",
            input.display()
        ))
    }
}

// ---- Drawing ----

/// Draws the dialogs that are open.
pub fn ui(app: &mut Workbench, ui: &mut egui::Ui) {
    app.poll_split_export();
    if app.split_dialog.open {
        // Another dataset may have been opened since the dialog was: start over for it.
        if let Some(doc) = &app.doc {
            app.split_dialog.prepare(&doc.dataset);
        }
        app.refresh_split_preview();
        split_dialog_ui(app, ui);
    }
    if app.interchange.open {
        interchange_ui(app, ui);
    }
}

/// The outcome line of a dialog, coloured by its level.
fn outcome_ui(ui: &mut egui::Ui, outcome: Option<&(Level, String)>) {
    if let Some((level, text)) = outcome {
        let color = match level {
            Level::Info => ui.visuals().text_color(),
            Level::Warning => super::theme::WARNING_TEXT,
            Level::Error => super::theme::ERROR_TEXT,
        };
        ui.colored_label(color, text.as_str());
    }
}

/// Where a dialog first opens: over the canvas, clear of the menu, the tool bar and the dataset
/// browser, so their buttons stay reachable while it is open.
fn dialog_origin(ui: &egui::Ui) -> egui::Pos2 {
    ui.ctx().content_rect().left_top() + egui::vec2(260.0, 90.0)
}

fn split_dialog_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let mut open = app.split_dialog.open;
    let running = app.split_dialog.is_running();
    let weeks: Vec<String> = app
        .doc
        .as_ref()
        .map(|d| {
            d.dataset
                .sequences
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let (done, total) = d.progress(i);
                    let week = s.weeks().map_or(String::new(), |w| format!("week {w}"));
                    format!("{week}  {done}/{total} done")
                })
                .collect()
        })
        .unwrap_or_default();
    let mut start = false;
    let mut cancel = false;
    let mut save_splits = false;
    let mut pick = false;
    egui::Window::new("Export split")
        .open(&mut open)
        .default_pos(dialog_origin(ui))
        .collapsible(false)
        .default_width(560.0)
        .show(ui.ctx(), |ui| {
            let d = &mut app.split_dialog;
            ui.add_enabled_ui(!running, |ui| {
                ui.label("Whole sequences go into one split each (no frame of a sequence is in two splits).");
                egui::Grid::new("split_assignment").striped(true).show(ui, |ui| {
                    ui.strong("Sequence");
                    ui.strong("Frames");
                    ui.strong("Split");
                    ui.end_row();
                    for (i, (name, split)) in d.assignment.iter_mut().enumerate() {
                        ui.label(name.as_str());
                        ui.label(weeks.get(i).map_or("", String::as_str));
                        ui.horizontal(|ui| {
                            ui.radio_value(split, Some(Split::Train), "Train");
                            ui.radio_value(split, Some(Split::Val), "Val");
                            ui.radio_value(split, Some(Split::Test), "Test");
                            ui.radio_value(split, None, "Not exported");
                        });
                        ui.end_row();
                    }
                });
                if ui
                    .button("Save to splits.json")
                    .on_hover_text("Keep these splits with the dataset (read by stemmark export --from-splits)")
                    .clicked()
                {
                    save_splits = true;
                }
                ui.separator();
                let a = &mut d.options.augment;
                egui::Grid::new("split_options").show(ui, |ui| {
                    ui.label("Rotations");
                    ui.add(egui::DragValue::new(&mut a.rotations).range(1..=64))
                        .on_hover_text("Rotations by k·360°/n (bilinear, with a validity mask)");
                    ui.label("Mirrors");
                    ui.add(egui::DragValue::new(&mut a.mirrors).range(1..=2))
                        .on_hover_text("1: none; 2: none and left-right");
                    ui.label("Crops");
                    ui.add(egui::DragValue::new(&mut a.crops).range(1..=64))
                        .on_hover_text("Random crops per rotation and mirror (seeded)");
                    ui.end_row();
                    ui.label("Crop size");
                    ui.add(egui::DragValue::new(&mut a.crop_size).range(16..=4096))
                        .on_hover_text("Side of a sample in pixels of the downsampled frame");
                    ui.label("Downsample");
                    ui.add(egui::DragValue::new(&mut a.downsample).range(1..=8))
                        .on_hover_text("Area-average downsampling factor");
                    ui.label("σ (px)");
                    ui.add(egui::DragValue::new(&mut a.sigma_px).range(0.5..=200.0).speed(0.1))
                        .on_hover_text("σ of the ground truth, in sample pixels");
                    ui.end_row();
                    ui.label("Seed");
                    ui.add(egui::DragValue::new(&mut a.seed))
                        .on_hover_text("The same seed gives the same bytes");
                    ui.end_row();
                });
                ui.horizontal(|ui| {
                    ui.label("Write");
                    ui.radio_value(&mut d.options.format, Format::Npy, "Augmented .npy samples");
                    ui.radio_value(&mut d.options.format, Format::Plantcentroids, "plantcentroids layout");
                });
                if d.options.format == Format::Npy {
                    ui.horizontal(|ui| {
                        ui.label("Input");
                        ui.radio_value(&mut d.options.dtype, InputDtype::Uint8, "uint8");
                        ui.radio_value(&mut d.options.dtype, InputDtype::Float32, "float32");
                    });
                }
                ui.checkbox(&mut d.options.include_unfinished, "Also export frames that are not done");
                ui.horizontal(|ui| {
                    let label = ui.label("Output folder");
                    ui.add(egui::TextEdit::singleline(&mut d.out).desired_width(360.0))
                        .labelled_by(label.id);
                    if ui.button("Choose…").clicked() {
                        pick = true;
                    }
                });
            });
            ui.separator();
            match d.preview() {
                Some(Ok(p)) => {
                    egui::Grid::new("split_plan").show(ui, |ui| {
                        for s in &p.splits {
                            ui.strong(s.split.name());
                            ui.label(s.sequences.join(", "));
                            ui.label(format!("{} frames", s.frames));
                            ui.label(format!("{} samples", s.samples));
                            ui.label(human_bytes(s.bytes));
                            ui.end_row();
                        }
                        ui.strong("total");
                        ui.label("");
                        ui.label("");
                        ui.label(format!("{} samples", p.samples));
                        ui.label(human_bytes(p.bytes));
                        ui.end_row();
                    });
                    if p.left_out > 0 {
                        ui.label(format!(
                            "{} frame(s) not done are left out (tick \"Also export frames that are not done\" to include them)",
                            p.left_out
                        ));
                    }
                }
                Some(Err(e)) => {
                    ui.colored_label(super::theme::ERROR_TEXT, e.as_str());
                }
                None => {}
            }
            let ready = matches!(d.preview(), Some(Ok(_)));
            ui.horizontal(|ui| {
                if let Some(job) = &d.job {
                    let done = job.done.load(Ordering::Relaxed);
                    let elapsed = job.started.elapsed().as_secs_f64();
                    let rate = if elapsed > 0.0 { done as f64 / elapsed } else { 0.0 };
                    let left = if rate > 0.0 {
                        format!(", {:.0} s left", (job.total - done.min(job.total)) as f64 / rate)
                    } else {
                        String::new()
                    };
                    ui.add(
                        egui::ProgressBar::new(job.fraction())
                            .desired_width(300.0)
                            .text(format!("{done} / {} samples, {rate:.1}/s{left}", job.total)),
                    );
                    let stopping = job.cancel.load(Ordering::Relaxed);
                    if ui
                        .add_enabled(!stopping, egui::Button::new(if stopping { "Stopping…" } else { "Cancel export" }))
                        .clicked()
                    {
                        cancel = true;
                    }
                } else if ui
                    .add_enabled(ready, egui::Button::new("Export"))
                    .on_hover_text("Write the splits on a background thread; a cancelled export resumes when run again into the same folder")
                    .clicked()
                {
                    start = true;
                }
            });
            outcome_ui(ui, d.outcome.as_ref());
        });
    app.split_dialog.open = open;
    if save_splits {
        app.save_splits_file();
    }
    if pick {
        app.pick_path(PickFor::SplitOutput, true, "Output folder of the export");
    }
    if start {
        app.start_split_export();
    }
    if cancel {
        app.cancel_split_export();
    }
}

fn interchange_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let mut open = app.interchange.open;
    let mut run = false;
    let mut pick: Option<bool> = None;
    let title = match app.interchange.mode {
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
            let d = &mut app.interchange;
            ui.horizontal(|ui| {
                ui.selectable_value(&mut d.mode, InterchangeMode::Import, "Import");
                ui.selectable_value(&mut d.mode, InterchangeMode::Export, "Export");
            });
            ui.horizontal(|ui| {
                ui.label("Format");
                for f in [
                    InteropFormat::Labelme,
                    InteropFormat::Coco,
                    InteropFormat::Cvat,
                ] {
                    ui.radio_value(&mut d.format, f, format_label(f));
                }
            });
            let (what, hint) = match (d.mode, d.format) {
                (InterchangeMode::Export, _) => ("Output folder", "a new or empty folder"),
                (InterchangeMode::Import, InteropFormat::Labelme) => (
                    "From",
                    "a .json file or a folder of them (one per sequence)",
                ),
                (InterchangeMode::Import, InteropFormat::Coco) => (
                    "From",
                    "a COCO .json file (one per sequence) or a folder of them",
                ),
                (InterchangeMode::Import, InteropFormat::Cvat) => (
                    "From",
                    "a CVAT .xml file (one per sequence) or a folder of them",
                ),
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
            }
            let action = match d.mode {
                InterchangeMode::Import => "Import",
                InterchangeMode::Export => "Export",
            };
            ui.horizontal(|ui| {
                if ui.button(format!("{action} now")).clicked() {
                    run = true;
                }
            });
            outcome_ui(ui, d.outcome.as_ref());
        });
    app.interchange.open = open;
    if let Some(folder) = pick {
        let title = match app.interchange.mode {
            InterchangeMode::Import => "Annotations to import",
            InterchangeMode::Export => "Folder to export the annotations into",
        };
        app.pick_path(PickFor::Interchange, folder, title);
    }
    if run {
        app.run_interchange();
    }
}
