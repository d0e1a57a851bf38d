//! The eframe application: the workbench's state and its frame loop. Each UI frame applies what
//! the background jobs that ended finished into (actions, from the registry [`Jobs`]) and
//! collects the workers' events, draws the panels (which only read the state and push
//! [`Action`]s), then applies the actions once ([`super::actions`]), then brings the textures up
//! to date.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui::TextureHandle;

use crate::annotate::{Document, FrameKey};
use crate::dataset::{ClassDef, FrameAnnotation, FrameImage, GeometryKind, Plant};
use crate::geometry::Point;
use crate::registration::Shift;

use super::actions::{Action, JobKey, Jobs};
use super::background::Finished;
use super::canvas::{CanvasView, Transform};
use super::command::Command;
use super::jobs::{JobSummary, Repaint};
use super::loader::{DEFAULT_CACHE_BYTES, Loader};
use super::maps::MapsState;
use super::messages::{Level, Message, Messages};
use super::opening::{Progress, Source, open_dataset};
use super::overlay::OverlayWorker;
use super::predict::ModelState;
use super::review::ReviewState;
use super::tools::{ToolKind, Tools};
use super::train::TrainState;
use super::transfer::{AddSequenceDialog, InterchangeDialog, NewDatasetDialog, SplitDialog};
use super::view::{Adjust, MarkerStyle, ViewMode};

/// A dataset being opened in the job [`JobKey::Opening`].
pub struct Opening {
    pub source: Source,
    pub progress: Arc<Progress>,
}

/// State of the ground-truth overlay.
pub struct OverlayState {
    pub enabled: bool,
    pub sigma_px: f64,
    /// 0 to 1.
    pub opacity: f32,
    /// The slider is being dragged: reduced resolution.
    pub dragging: bool,
    pub texture: Option<TextureHandle>,
    /// What the current texture (or the request in flight) shows.
    pub shown: Option<(FrameKey, u64, u64)>,
    pub revision: u64,
    pub last_ms: Option<f64>,
}

/// Timing of the last frame switch.
#[derive(Clone, Debug)]
pub struct SwitchTiming {
    pub key: FrameKey,
    pub started: Instant,
    pub prefetched: bool,
    pub on_screen_ms: Option<f64>,
}

/// The texture of the frame on screen.
pub struct FrameTexture {
    pub key: FrameKey,
    pub mode: ViewMode,
    pub adjust: Adjust,
    pub handle: TextureHandle,
    pub image: Arc<FrameImage>,
}

/// Proposals copied from the previous frame, not accepted yet.
pub struct Proposals {
    pub key: FrameKey,
    pub plants: Vec<Plant>,
    pub shift: Shift,
}

/// What the text fields of the menu bar and the browser hold.
#[derive(Default)]
pub struct Inputs {
    /// The dataset folder typed next to Open.
    pub path: String,
    /// The folder typed for Save as….
    pub save_as: String,
    /// The frame number typed into Go to frame.
    pub goto: String,
}

/// The workbench application.
pub struct Workbench {
    pub(super) repaint: Repaint,
    /// The editing service of the open dataset: every change to an annotation goes through it.
    pub(super) doc: Option<Document>,
    pub(super) opening: Option<Opening>,
    pub(super) loader: Loader,
    pub(super) overlay_worker: OverlayWorker,
    pub(super) overlay: OverlayState,
    /// The model, its predictions and their overlay.
    pub(super) model: ModelState,
    /// Review mode: the predictions' errors.
    pub(super) review: ReviewState,
    /// The landmark map view.
    pub(super) maps: MapsState,
    /// Training the model on the dataset, and the dataset's models.
    pub(super) train: TrainState,
    /// (sequence index, frame index) on screen.
    pub(super) current: (usize, usize),
    pub(super) tools: Tools,
    pub(super) class_index: usize,
    pub(super) view: CanvasView,
    pub(super) mode: ViewMode,
    pub(super) adjust: Adjust,
    pub(super) markers: MarkerStyle,
    /// The σ of the kept view settings, which a dataset's default does not replace.
    pub(super) kept_sigma_px: Option<f64>,
    pub(super) texture: Option<FrameTexture>,
    pub(super) messages: Messages,
    pub(super) help_open: bool,
    pub(super) inputs: Inputs,
    /// What the panels asked for during this frame, applied after it.
    pub(super) actions: Vec<Action>,
    pub(super) transform: Option<Transform>,
    pub(super) pointer_in_image: Option<Point>,
    pub(super) switch: Option<SwitchTiming>,
    pub(super) proposals: Option<Proposals>,
    /// Every background job, under the key of what it is for; each finishes into an action.
    pub(super) jobs: Jobs,
    pub(super) split_dialog: SplitDialog,
    pub(super) interchange: InterchangeDialog,
    pub(super) new_dataset: NewDatasetDialog,
    pub(super) add_sequence: AddSequenceDialog,
    pub(super) title: String,
    pub(super) pan_grab: bool,
}

impl Workbench {
    /// The workbench, opening `source` in a job at once.
    pub fn new(source: Source) -> anyhow::Result<Self> {
        let repaint = Repaint::default();
        let r1 = repaint.clone();
        let r2 = repaint.clone();
        let loader = Loader::spawn(DEFAULT_CACHE_BYTES, repaint.clone(), move || r1.request())?;
        let overlay_worker = OverlayWorker::spawn(r2)?;
        let model = ModelState::new(repaint.clone())?;
        let mut app = Self {
            repaint: repaint.clone(),
            doc: None,
            opening: None,
            loader,
            overlay_worker,
            overlay: OverlayState {
                enabled: false,
                sigma_px: 17.0,
                opacity: 0.6,
                dragging: false,
                texture: None,
                shown: None,
                revision: 0,
                last_ms: None,
            },
            model,
            review: ReviewState::default(),
            maps: MapsState::default(),
            train: TrainState::default(),
            current: (0, 0),
            tools: Tools::new(),
            class_index: 0,
            view: CanvasView::default(),
            mode: ViewMode::Rgb,
            adjust: Adjust::default(),
            markers: MarkerStyle::default(),
            kept_sigma_px: None,
            texture: None,
            messages: Messages::default(),
            help_open: false,
            inputs: Inputs::default(),
            actions: Vec::new(),
            transform: None,
            pointer_in_image: None,
            switch: None,
            proposals: None,
            jobs: Jobs::new(repaint.clone()),
            split_dialog: SplitDialog::default(),
            interchange: InterchangeDialog::default(),
            new_dataset: NewDatasetDialog::default(),
            add_sequence: AddSequenceDialog::default(),
            title: "stemmark".to_owned(),
            pan_grab: false,
        };
        app.open(source);
        Ok(app)
    }

    /// Starts opening a dataset (the current one stays until the new one is ready).
    pub fn open(&mut self, source: Source) {
        let progress = Arc::new(Progress::default());
        let thread_progress = Arc::clone(&progress);
        let thread_source = source.clone();
        let finished_source = source.clone();
        let job = self.jobs.spawn(
            JobKey::Opening,
            "Opening",
            move |_| open_dataset(&thread_source, &thread_progress),
            move |outcome| {
                Finished::Opened {
                    source: finished_source,
                    outcome: outcome.and_then(|r| r).map(Box::new),
                }
                .into()
            },
        );
        match job {
            Ok(()) => self.opening = Some(Opening { source, progress }),
            Err(e) => self.message(Level::Error, e),
        }
    }

    // ---- Queries (also used by the tests) ----

    /// Whether a dataset is being opened (or the demo generated).
    pub fn is_opening(&self) -> bool {
        self.opening.is_some()
    }

    /// Whether the job `key` runs.
    pub fn is_running(&self, key: JobKey) -> bool {
        self.jobs.is_running(key)
    }

    /// The opened document.
    pub fn document(&self) -> Option<&Document> {
        self.doc.as_ref()
    }

    pub fn current_key(&self) -> Option<FrameKey> {
        self.doc.as_ref()?.key(self.current.0, self.current.1)
    }

    /// The files of the frame on screen.
    pub fn current_frame_files(&self) -> Option<crate::dataset::Frame> {
        let (s, f) = self.current;
        self.doc
            .as_ref()?
            .dataset
            .sequences
            .get(s)?
            .frames
            .get(f)
            .cloned()
    }

    /// The annotation on screen.
    pub fn current_annotation(&self) -> Option<&FrameAnnotation> {
        let key = self.current_key()?;
        self.doc.as_ref()?.loaded_annotation(&key)
    }

    /// Zoom and pan of the canvas.
    pub fn canvas_view(&self) -> CanvasView {
        self.view
    }

    pub fn tool(&self) -> ToolKind {
        self.tools.kind
    }

    pub fn selection(&self) -> &BTreeSet<u64> {
        &self.tools.selection
    }

    /// The window title: dataset and frame.
    pub fn title(&self) -> &str {
        &self.title
    }

    /// Whether the frame on screen has its image shown.
    pub fn frame_on_screen(&self) -> bool {
        match (&self.texture, self.current_key()) {
            (Some(t), Some(k)) => t.key == k,
            _ => false,
        }
    }

    /// The decoded image the canvas shows for the frame on screen.
    pub fn image_on_screen(&self) -> Option<&crate::dataset::FrameImage> {
        let key = self.current_key()?;
        self.texture
            .as_ref()
            .filter(|t| t.key == key)
            .map(|t| &*t.image)
    }

    /// The size of the frame on screen's texture (smaller than the image where the image is
    /// larger than the GPU's largest texture).
    pub fn frame_texture_size(&self) -> Option<[usize; 2]> {
        let key = self.current_key()?;
        self.texture
            .as_ref()
            .filter(|t| t.key == key)
            .map(|t| t.handle.size())
    }

    /// Where an image point was on screen in the last UI frame.
    pub fn ui_from_image(&self, p: Point) -> Option<egui::Pos2> {
        self.transform.map(|t| t.ui_from_image(p))
    }

    /// The canvas's rectangle on screen in the last UI frame a frame was drawn in.
    pub fn canvas_rect(&self) -> Option<egui::Rect> {
        self.transform.map(|t| t.canvas_in_ui)
    }

    /// Whether every edit handed to the autosave worker is confirmed on disk.
    pub fn all_saved(&self) -> bool {
        self.doc.as_ref().is_none_or(Document::all_saved)
    }

    pub fn messages(&self) -> &[Message] {
        self.messages.log()
    }

    pub fn canvas_message(&self) -> Option<&str> {
        self.messages.canvas().map(|m| m.text.as_str())
    }

    pub fn last_switch(&self) -> Option<&SwitchTiming> {
        self.switch.as_ref()
    }

    pub fn overlay_compute_ms(&self) -> Option<f64> {
        self.overlay.last_ms
    }

    /// Sets the overlay's σ (as the slider does).
    pub fn set_overlay(&mut self, enabled: bool, sigma_px: f64) {
        self.overlay.enabled = enabled;
        self.overlay.sigma_px = sigma_px;
    }

    pub fn cache_usage(&self) -> (usize, usize) {
        self.loader.cache_usage()
    }

    /// Types `path` into the "Save as…" folder field of the menu bar.
    pub fn set_save_as_folder(&mut self, path: &str) {
        self.inputs.save_as = path.to_owned();
    }

    /// Queues a command as a menu, button or key would (applied after the next UI frame).
    pub fn queue(&mut self, command: Command) {
        self.actions.push(Action::Command(command));
    }

    /// What runs in the background, as the status bar lists it: every named job (the registry
    /// lists each one while it is held), then what the model thread is doing.
    pub fn running_jobs(&self) -> Vec<JobSummary> {
        let mut jobs = self.repaint.running();
        jobs.extend(self.model.worker_jobs());
        jobs
    }

    pub(super) fn classes(&self) -> &[ClassDef] {
        self.doc
            .as_ref()
            .map_or(&[][..], |d| d.dataset.meta.classes.as_slice())
    }

    /// The name of the class new plants get.
    pub fn current_class_name(&self) -> Option<String> {
        self.current_class().map(|c| c.name.clone())
    }

    pub(super) fn current_class(&self) -> Option<&ClassDef> {
        self.classes().get(self.class_index)
    }

    pub(super) fn message(&mut self, level: Level, text: String) {
        self.messages.push(level, text);
    }

    pub(super) fn canvas_error(&mut self, text: String) {
        self.messages.canvas_error(text);
    }

    /// Writes every edit handed to autosave before the process ends (window closed, or a
    /// termination signal); what could not be written is logged, naming the frames.
    pub fn flush_before_exit(&mut self) {
        for closed in self.jobs.wait(|key| matches!(key, JobKey::Closing(_))) {
            if let Action::Finished(finished) = closed
                && let Finished::Closed(Err(e)) = *finished
            {
                tracing::error!("{e}");
            }
        }
        let Some(doc) = &self.doc else {
            return;
        };
        match doc.flush() {
            Some(report) if !report.all_saved() => tracing::error!(
                "closing with unsaved frames: failed {:?} (kept outside the dataset in {:?}), in \
                 conflict {:?} (the workbench's versions kept in {:?})",
                report.failed,
                report.recovered,
                report.conflicts,
                report.kept
            ),
            Some(_) => tracing::info!("every edit is on disk; closing"),
            None => {}
        }
    }

    // ---- The frame loop ----

    /// Draws the whole UI into `ui` and applies what the user asked for. eframe calls it through
    /// [`eframe::App::ui`]; the tests call it directly.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.repaint.set(&ctx);
        // What the jobs finished into is applied first, so the panels draw their results.
        while let Some(finished) = self.jobs.next_finished() {
            self.apply(finished, &ctx);
        }
        self.poll_background();
        self.handle_dropped_files(&ctx);
        if ctx.input(|i| i.events.contains(&egui::Event::WindowFocused(true)))
            && let (Some(doc), Some(key)) = (&self.doc, self.current_key())
        {
            // Back from another program, which may have changed the frame on screen.
            doc.check_on_disk(&key);
        }
        self.collect_shortcuts(&ctx);
        self.update_dialogs();
        super::panels::ui(self, ui);
        let actions = std::mem::take(&mut self.actions);
        for action in actions {
            self.apply(action, &ctx);
        }
        self.update_texture(&ctx);
        self.update_overlay(&ctx);
        self.update_prediction_overlay(&ctx);
        self.update_review(&ctx);
        self.update_review_map(&ctx);
        self.update_maps();
        self.update_title(&ctx);
        if !self.running_jobs().is_empty()
            || self.model.is_busy()
            || self.doc.as_ref().is_some_and(|d| !d.all_saved())
        {
            ctx.request_repaint_after(Duration::from_millis(50));
        }
    }

    pub(super) fn install(&mut self, doc: Document) {
        // Dropping the old document flushes its autosave and releases its lock: in a job.
        if let Some(old) = self.doc.take() {
            let name = format!("Closing {}", old.name());
            let key = JobKey::Closing(self.jobs.serial());
            let closing = self.jobs.spawn(
                key,
                &name,
                move |_| drop(old),
                |outcome| Finished::Closed(outcome).into(),
            );
            if let Err(e) = closing {
                self.message(Level::Warning, e);
            }
        }
        // What the jobs of the dataset it replaces would bring in is for that dataset.
        self.jobs.forget(|key| key.of_dataset());
        let notices = doc.notices().to_vec();
        let read_only = doc.read_only.clone();
        self.overlay.sigma_px = self
            .kept_sigma_px
            .unwrap_or(doc.dataset.meta.default_sigma_px)
            .clamp(1.0, 60.0);
        self.current = doc.first_unfinished();
        self.class_index = doc
            .dataset
            .meta
            .classes
            .iter()
            .position(|c| c.geometry == GeometryKind::Point)
            .unwrap_or(0);
        let name = doc.name().to_owned();
        let frames = doc.dataset.frame_count();
        self.doc = Some(doc);
        self.tools = Tools::new();
        self.texture = None;
        self.proposals = None;
        self.model.forget_dataset();
        self.review.forget_dataset();
        self.train.forget_dataset();
        self.view = CanvasView::default();
        let frames = super::messages::count(frames, "frame", "frames");
        self.message(Level::Info, format!("Opened {name} ({frames})"));
        for notice in notices {
            self.message(Level::Warning, notice);
        }
        if let Some(reason) = read_only {
            self.message(Level::Warning, format!("Read-only: {reason}"));
        }
        self.go_to(self.current.0, self.current.1);
    }

    fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        if let Some(path) = dropped.into_iter().next() {
            self.actions.push(Action::Open(Source::Path(path)));
        }
    }

    fn collect_shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        // The help window is modal: only its own key reaches the workbench.
        let help_open = self.help_open;
        let pressed: Vec<Command> = ctx.input_mut(|i| {
            Command::by_shortcut_specificity()
                .into_iter()
                .filter(|(c, _)| !help_open || *c == Command::ShowHelp)
                .filter(|(_, s)| i.consume_shortcut(s))
                .map(|(c, _)| c)
                .collect()
        });
        self.actions
            .extend(pressed.into_iter().map(Action::Command));
    }

    fn update_title(&mut self, ctx: &egui::Context) {
        let title = match (&self.doc, self.current_key()) {
            (Some(doc), Some(key)) => {
                let n = doc
                    .dataset
                    .sequences
                    .get(self.current.0)
                    .map_or(0, |s| s.frames.len());
                format!(
                    "stemmark — {} — {} ({}/{}){}",
                    doc.name(),
                    key,
                    self.current.1 + 1,
                    n,
                    if doc.read_only.is_some() {
                        " [read-only]"
                    } else {
                        ""
                    }
                )
            }
            _ => "stemmark".to_owned(),
        };
        if title != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
    }
}

impl Drop for Workbench {
    /// A training still running stops at its next step with a checkpoint (Resume, or `stemmark
    /// train --resume`, goes on); the window waits for it a while. Every other job is asked to
    /// stop when the registry goes.
    fn drop(&mut self) {
        self.jobs
            .stop_and_wait(JobKey::Training, super::train::STOP_WAIT);
    }
}

impl eframe::App for Workbench {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        Workbench::ui(self, ui);
    }
}
