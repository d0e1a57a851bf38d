//! The "Export split…" dialog: whole sequences into train, validation and test splits, the
//! augmentation options, a preview of what would be written (planned from the annotations in
//! memory), and the export itself as a background job with progress and cancel. The dataset's
//! `splits.json` is read into the dialog and written from it in jobs too.

mod splits_file;

use std::path::PathBuf;
use std::time::Instant;

use crate::annotate::{Document, FrameKey, Snapshot};
use crate::dataset::{Dataset, Frame, FrameStatus, Sequence};
use crate::export::{
    AugmentParams, ExportError, ExportOptions, ExportPlan, ExportSummary, Format, InputDtype,
    Split, SplitSpec, plan_with, run_export,
};

use super::super::actions::{Action, JobKey, Jobs};
use super::super::app::Workbench;
use super::super::messages::{Level, count};
use super::{PickFor, TransferDone, dialog_origin, human_bytes, outcome_ui};
use splits_file::assignment_of;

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
pub struct PreviewKey {
    spec: SplitSpec,
    options: ExportOptions,
    statuses: Vec<Option<FrameStatus>>,
}

/// The split export running in the job [`JobKey::SplitExport`]: where it writes and how many
/// samples it makes.
pub struct Exporting {
    pub out: PathBuf,
    pub total: usize,
}

impl Exporting {
    /// The fraction done when `done` samples are written or found already there.
    pub fn fraction(&self, done: usize) -> f32 {
        if self.total == 0 {
            return 1.0;
        }
        done as f32 / self.total as f32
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
    /// What the preview being planned in [`JobKey::SplitPreview`] is of (in a job: the
    /// plantcentroids sizes read the image files).
    planning: Option<PreviewKey>,
    /// The export running, if one is.
    pub exporting: Option<Exporting>,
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

    /// The last preview computed (of the current settings unless a newer one is planned).
    pub fn preview(&self) -> Option<&Result<PlanPreview, String>> {
        self.preview.as_ref().map(|(_, p)| p)
    }

    /// Drops the preview being planned, with the key it was planned for.
    fn stop_planning(&mut self, jobs: &mut Jobs) {
        self.planning = None;
        jobs.forget(|key| *key == JobKey::SplitPreview);
    }

    /// Sets up the dialog for `dataset` (once per dataset): every sequence unassigned until the
    /// splits of `splits.json` are read (in a job) when the dataset has one, the dataset's σ, and
    /// an output folder next to the dataset.
    pub(super) fn prepare(&mut self, dataset: &Dataset, jobs: &mut Jobs) {
        if self.root.as_deref() == Some(dataset.root.as_path()) {
            return;
        }
        self.root = Some(dataset.root.clone());
        self.preview = None;
        self.stop_planning(jobs);
        self.outcome = None;
        self.assignment = assignment_of(dataset, None);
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
        self.start_reading_splits(dataset.root.clone(), jobs);
    }
}
/// Plans an export of `spec` from the annotations of `snapshot`.
fn plan_from(
    snapshot: &Snapshot,
    spec: &SplitSpec,
    options: &ExportOptions,
) -> Result<ExportPlan, String> {
    let load = |seq: &Sequence, frame: &Frame| {
        snapshot
            .held_annotation(seq, frame)
            .map_err(ExportError::InvalidParams)
    };
    plan_with(&snapshot.dataset, spec, options, &load).map_err(|e| e.to_string())
}

impl Workbench {
    /// Opens the "Export split…" dialog for the open dataset.
    pub(in crate::gui) fn open_split_dialog(&mut self) {
        let Some(doc) = &self.doc else {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        };
        self.split_dialog.prepare(&doc.dataset, &mut self.jobs);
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
    pub(in crate::gui) fn plan_split_export(&self) -> Result<ExportPlan, String> {
        let doc = self.doc.as_ref().ok_or("no dataset is open")?;
        plan_from(
            &doc.snapshot(),
            &self.split_dialog.spec(),
            &self.split_dialog.options,
        )
    }

    /// Plans the preview again, in a job, when the splits, the options or a frame's status
    /// changed; takes the preview of the settings still current when the job is done.
    pub(in crate::gui) fn refresh_split_preview(&mut self) {
        let Some(doc) = &self.doc else { return };
        if self.jobs.is_running(JobKey::SplitsRead) {
            // The assignment is not the dataset's yet.
            return;
        }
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
        let dialog = &self.split_dialog;
        let is_key = |k: Option<&PreviewKey>| k == Some(&key);
        if is_key(dialog.preview.as_ref().map(|(k, _)| k)) || is_key(dialog.planning.as_ref()) {
            return;
        }
        if key.spec.splits.is_empty() {
            let text = "Put at least one sequence into Train, Val or Test".to_owned();
            self.split_dialog.preview = Some((key, Err(text)));
            self.split_dialog.stop_planning(&mut self.jobs);
            return;
        }
        // A job of older settings is replaced: its preview is not taken.
        let snapshot = doc.snapshot();
        let (spec, options) = (key.spec.clone(), key.options.clone());
        let planned = key.clone();
        let job = self.jobs.spawn(
            JobKey::SplitPreview,
            "Planning the export",
            move |_| plan_from(&snapshot, &spec, &options).map(|p| PlanPreview::of(&p)),
            move |outcome| {
                TransferDone::SplitPreview(Box::new((planned, outcome.and_then(|p| p)))).into()
            },
        );
        match job {
            Ok(()) => self.split_dialog.planning = Some(key),
            Err(e) => self.split_dialog.preview = Some((key, Err(e))),
        }
    }

    /// The preview of `key` is planned.
    pub(in crate::gui) fn split_preview_planned(
        &mut self,
        key: PreviewKey,
        preview: Result<PlanPreview, String>,
    ) {
        if self.split_dialog.planning.as_ref() == Some(&key) {
            self.split_dialog.planning = None;
        }
        self.split_dialog.preview = Some((key, preview));
    }

    /// Starts the export on a background thread.
    pub fn start_split_export(&mut self) {
        if self.jobs.is_running(JobKey::SplitExport) {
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
        let thread_out = out.clone();
        let started = Instant::now();
        let job = self.jobs.spawn(
            JobKey::SplitExport,
            "Export split",
            move |progress| {
                let report = |n: usize, total: usize| {
                    let (done, _) = progress.done_total();
                    progress.set(done.max(n), total);
                };
                run_export(&plan, &thread_out, &report, progress.cancel_flag())
                    .map_err(|e| e.to_string())
            },
            move |outcome| {
                TransferDone::SplitExported {
                    outcome: outcome.and_then(|r| r),
                    seconds: started.elapsed().as_secs_f64(),
                }
                .into()
            },
        );
        match job {
            Ok(()) => {
                self.split_dialog.outcome = None;
                self.split_dialog.exporting = Some(Exporting { out, total });
            }
            Err(e) => self.split_dialog.outcome = Some((Level::Error, e)),
        }
    }

    /// Asks the running export to stop after the samples in flight.
    pub fn cancel_split_export(&mut self) {
        self.jobs.cancel(JobKey::SplitExport);
    }

    /// The export ended after `seconds`: its outcome line.
    pub(in crate::gui) fn split_exported(
        &mut self,
        outcome: Result<ExportSummary, String>,
        seconds: f64,
    ) {
        let out = self
            .split_dialog
            .exporting
            .take()
            .map(|e| e.out.display().to_string())
            .unwrap_or_default();
        let result =
            outcome.map_err(|e| format!("{e}; run the export into {out} again to complete it"));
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
}

pub(super) fn ui(
    dialog: &mut SplitDialog,
    doc: Option<&Document>,
    jobs: &Jobs,
    ui: &mut egui::Ui,
    out: &mut Vec<Action>,
) {
    let mut open = dialog.open;
    let running = jobs.is_running(JobKey::SplitExport);
    // The assignment waits for splits.json to be read, and its save to be written.
    let busy =
        running || jobs.is_running(JobKey::SplitsRead) || jobs.is_running(JobKey::SplitsSave);
    let weeks: Vec<String> = doc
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
            let d = &mut *dialog;
            ui.add_enabled_ui(!busy, |ui| {
                ui.label("Whole sequences go into one split each (no frame of a sequence is in two splits).");
                egui::Grid::new("split_assignment").striped(true).show(ui, |ui| {
                    ui.strong("Sequence");
                    ui.strong("Week, frames done");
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
            if jobs.is_running(JobKey::SplitPreview) {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label("Planning the export of these settings…");
                });
            }
            match d.preview() {
                Some(Ok(p)) => {
                    egui::Grid::new("split_plan").show(ui, |ui| {
                        for s in &p.splits {
                            ui.strong(s.split.name());
                            ui.label(s.sequences.join(", "));
                            ui.label(count(s.frames, "frame", "frames"));
                            ui.label(count(s.samples, "sample", "samples"));
                            ui.label(human_bytes(s.bytes));
                            ui.end_row();
                        }
                        ui.strong("total");
                        ui.label("");
                        ui.label("");
                        ui.label(count(p.samples, "sample", "samples"));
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
                    ui.colored_label(crate::gui::theme::ERROR_TEXT, e.as_str());
                }
                None => {}
            }
            let ready = matches!(d.preview(), Some(Ok(_)));
            ui.horizontal(|ui| {
                if let (Some(job), Some(progress)) =
                    (&d.exporting, jobs.progress(JobKey::SplitExport))
                {
                    let done = progress.done_total().0;
                    let elapsed = jobs.elapsed_secs(JobKey::SplitExport).unwrap_or(0.0);
                    let rate = if elapsed > 0.0 { done as f64 / elapsed } else { 0.0 };
                    let left = if rate > 0.0 {
                        format!(", {:.0} s left", (job.total - done.min(job.total)) as f64 / rate)
                    } else {
                        String::new()
                    };
                    ui.add(
                        egui::ProgressBar::new(job.fraction(done))
                            .desired_width(300.0)
                            .text(format!("{done} / {} samples, {rate:.1}/s{left}", job.total)),
                    );
                    let stopping = progress.is_cancelled();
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
    dialog.open = open;
    if save_splits {
        out.push(Action::SaveSplits);
    }
    if pick {
        out.push(Action::PickPath {
            purpose: PickFor::SplitOutput,
            folder: true,
            title: "Output folder of the export".into(),
        });
    }
    if start {
        out.push(Action::StartSplitExport);
    }
    if cancel {
        out.push(Action::CancelSplitExport);
    }
}
