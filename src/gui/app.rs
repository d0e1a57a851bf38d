//! The eframe application: state, the frame loop, and [`Workbench::run_command`], where every
//! [`Command`] collected during a frame is applied once, after it.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use egui::{ColorImage, TextureHandle, TextureOptions};

use crate::annotate::{Edit, FrameKey, SaveEvent, proposals_from_previous, without_duplicates};
use crate::dataset::{ClassDef, FrameAnnotation, FrameImage, FrameStatus, GeometryKind, Plant};
use crate::geometry::Point;
use crate::registration::{Shift, estimate_shift};

use super::canvas::{CanvasView, Transform};
use super::command::Command;
use super::document::{Document, Progress, Source, open_dataset};
use super::loader::{DEFAULT_CACHE_BYTES, LoadRequest, Loader};
use super::overlay::{OverlayImage, OverlayRequest, OverlayWorker};
use super::predict::{ModelSource, ModelState};
use super::tools::{ToolEffect, ToolInput, ToolKind, Tools};
use super::transfer::{InterchangeDialog, InterchangeMode, PickFor, SplitDialog};
use super::view::{Adjust, ViewMode, render_rgba};

/// How many frames ahead and behind the loader prefetches.
const PREFETCH_AHEAD: usize = 2;
const PREFETCH_BEHIND: usize = 1;

/// A message for the user.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub text: String,
    pub level: Level,
    pub at: Instant,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// A repaint handle that threads can use before the context exists (tests build the app first).
#[derive(Clone, Default)]
pub struct Repaint(Arc<Mutex<Option<egui::Context>>>);

impl Repaint {
    pub fn request(&self) {
        if let Ok(guard) = self.0.lock()
            && let Some(ctx) = guard.as_ref()
        {
            ctx.request_repaint();
        }
    }

    fn set(&self, ctx: &egui::Context) {
        if let Ok(mut guard) = self.0.lock()
            && guard.is_none()
        {
            *guard = Some(ctx.clone());
        }
    }
}

/// A dataset being opened on a background thread.
pub struct Opening {
    pub source: Source,
    pub progress: Arc<Progress>,
    result: Receiver<Result<Document, String>>,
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

/// The workbench application.
pub struct Workbench {
    pub(super) repaint: Repaint,
    pub(super) doc: Option<Document>,
    pub(super) opening: Option<Opening>,
    pub(super) loader: Loader,
    pub(super) overlay_worker: OverlayWorker,
    pub(super) overlay: OverlayState,
    /// The model, its predictions and their overlay.
    pub(super) model: ModelState,
    /// (sequence index, frame index) on screen.
    pub(super) current: (usize, usize),
    pub(super) tools: Tools,
    pub(super) class_index: usize,
    pub(super) view: CanvasView,
    pub(super) mode: ViewMode,
    pub(super) adjust: Adjust,
    pub(super) texture: Option<FrameTexture>,
    pub(super) messages: Vec<Message>,
    /// A refusal or error shown on the canvas until the next edit.
    pub(super) canvas_message: Option<Message>,
    pub(super) help_open: bool,
    pub(super) path_input: String,
    pub(super) save_as_input: String,
    pub(super) goto_input: String,
    pub(super) commands: Vec<Command>,
    pub(super) transform: Option<Transform>,
    pub(super) pointer_in_image: Option<Point>,
    pub(super) switch: Option<SwitchTiming>,
    pub(super) proposals: Option<Proposals>,
    pub(super) proposal_job: Option<(FrameKey, Receiver<Proposals>)>,
    /// A native file dialog open on a background thread, and what its path is for.
    pub(super) dialog: Option<(PickFor, Receiver<Option<PathBuf>>)>,
    pub(super) split_dialog: SplitDialog,
    pub(super) interchange: InterchangeDialog,
    pub(super) title: String,
    pub(super) pan_grab: bool,
}

impl Workbench {
    /// The workbench, opening `source` on a background thread at once.
    pub fn new(source: Source) -> anyhow::Result<Self> {
        let repaint = Repaint::default();
        let r1 = repaint.clone();
        let r2 = repaint.clone();
        let loader = Loader::spawn(DEFAULT_CACHE_BYTES, Box::new(move || r1.request()))?;
        let overlay_worker = OverlayWorker::spawn(Box::new(move || r2.request()))?;
        let model = ModelState::new(repaint.clone())?;
        let mut app = Self {
            repaint,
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
            current: (0, 0),
            tools: Tools::new(),
            class_index: 0,
            view: CanvasView::default(),
            mode: ViewMode::Rgb,
            adjust: Adjust::default(),
            texture: None,
            messages: Vec::new(),
            canvas_message: None,
            help_open: false,
            path_input: String::new(),
            save_as_input: String::new(),
            goto_input: String::new(),
            commands: Vec::new(),
            transform: None,
            pointer_in_image: None,
            switch: None,
            proposals: None,
            proposal_job: None,
            dialog: None,
            split_dialog: SplitDialog::default(),
            interchange: InterchangeDialog::default(),
            title: "stemmark".to_owned(),
            pan_grab: false,
        };
        app.open(source);
        Ok(app)
    }

    /// Starts opening a dataset (the current one stays until the new one is ready).
    pub fn open(&mut self, source: Source) {
        let progress = Arc::new(Progress::default());
        let (tx, rx) = mpsc::channel();
        let thread_progress = Arc::clone(&progress);
        let thread_source = source.clone();
        let repaint = self.repaint.clone();
        let spawned = std::thread::Builder::new()
            .name("stemmark-open".to_owned())
            .spawn(move || {
                let result = open_dataset(&thread_source, &thread_progress);
                let _ = tx.send(result);
                repaint.request();
            });
        match spawned {
            Ok(_) => {
                self.opening = Some(Opening {
                    source,
                    progress,
                    result: rx,
                });
            }
            Err(e) => self.message(
                Level::Error,
                format!("cannot start opening the dataset: {e}"),
            ),
        }
    }

    // ---- Queries (also used by the tests) ----

    /// Whether a dataset is being opened (or the demo generated).
    pub fn is_opening(&self) -> bool {
        self.opening.is_some()
    }

    /// The opened document.
    pub fn document(&self) -> Option<&Document> {
        self.doc.as_ref()
    }

    pub fn current_key(&self) -> Option<FrameKey> {
        self.doc.as_ref()?.key(self.current.0, self.current.1)
    }

    /// The annotation on screen.
    pub fn current_annotation(&self) -> Option<&FrameAnnotation> {
        let key = self.current_key()?;
        self.doc.as_ref()?.annotations.get(&key)?.as_ref().ok()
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

    /// Where an image point was on screen in the last UI frame.
    pub fn ui_from_image(&self, p: Point) -> Option<egui::Pos2> {
        self.transform.map(|t| t.ui_from_image(p))
    }

    /// Whether every edit handed to the autosave worker is confirmed on disk.
    pub fn all_saved(&self) -> bool {
        self.doc.as_ref().is_none_or(|d| d.unsaved.is_empty())
    }

    pub fn messages(&self) -> &[Message] {
        &self.messages
    }

    pub fn canvas_message(&self) -> Option<&str> {
        self.canvas_message.as_ref().map(|m| m.text.as_str())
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
        self.save_as_input = path.to_owned();
    }

    /// Queues a command as a menu, button or key would (applied after the next UI frame).
    pub fn queue(&mut self, command: Command) {
        self.commands.push(command);
    }

    pub(super) fn classes(&self) -> &[ClassDef] {
        self.doc
            .as_ref()
            .map_or(&[][..], |d| d.dataset.meta.classes.as_slice())
    }

    pub(super) fn current_class(&self) -> Option<&ClassDef> {
        self.classes().get(self.class_index)
    }

    pub(super) fn message(&mut self, level: Level, text: String) {
        match level {
            Level::Error => tracing::error!("{text}"),
            Level::Warning => tracing::warn!("{text}"),
            Level::Info => tracing::info!("{text}"),
        }
        self.messages.push(Message {
            text,
            level,
            at: Instant::now(),
        });
        if self.messages.len() > 50 {
            self.messages.remove(0);
        }
    }

    pub(super) fn canvas_error(&mut self, text: String) {
        self.canvas_message = Some(Message {
            text,
            level: Level::Error,
            at: Instant::now(),
        });
    }

    // ---- The frame loop ----

    /// Draws the whole UI into `ui` and applies what the user asked for. eframe calls it through
    /// [`eframe::App::ui`]; the tests call it directly.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.repaint.set(&ctx);
        self.poll_background(&ctx);
        self.handle_dropped_files(&ctx);
        self.collect_shortcuts(&ctx);
        super::panels::ui(self, ui);
        self.update_texture(&ctx);
        self.update_overlay(&ctx);
        self.update_prediction_overlay(&ctx);
        let commands = std::mem::take(&mut self.commands);
        for command in commands {
            self.run_command(command, &ctx);
        }
        self.update_title(&ctx);
        if self.opening.is_some()
            || self.proposal_job.is_some()
            || self.dialog.is_some()
            || self.split_dialog.is_running()
            || self.model.is_busy()
            || self.doc.as_ref().is_some_and(|d| !d.unsaved.is_empty())
        {
            ctx.request_repaint_after(Duration::from_millis(50));
        }
    }

    fn poll_background(&mut self, ctx: &egui::Context) {
        if let Some(opening) = &self.opening
            && let Ok(result) = opening.result.try_recv()
        {
            let source = opening.source.clone();
            self.opening = None;
            match result {
                Ok(doc) => self.install(doc),
                Err(e) => {
                    let what = match source {
                        Source::Path(p) => p.display().to_string(),
                        Source::Demo(p) => format!("the demo dataset in {}", p.display()),
                    };
                    self.message(Level::Error, format!("cannot open {what}: {e}"));
                }
            }
        }
        let events = self
            .doc
            .as_ref()
            .and_then(|d| d.autosave.as_ref())
            .map(|a| a.poll())
            .unwrap_or_default();
        for event in events {
            self.on_save_event(event);
        }
        for key in self.loader.poll() {
            if self.current_key().as_ref() == Some(&key) {
                ctx.request_repaint();
            }
        }
        if let Some((key, rx)) = &self.proposal_job
            && let Ok(proposals) = rx.try_recv()
        {
            let key = key.clone();
            self.proposal_job = None;
            if self.current_key() == Some(key) {
                let n = proposals.plants.len();
                let shift = proposals.shift;
                self.proposals = Some(proposals);
                self.message(
                    Level::Info,
                    format!(
                        "{n} proposal{} from the previous frame (shift {:.1}, {:.1} px{}): accept \
                         all with Shift+A, one by clicking it, or drop them with Shift+X",
                        if n == 1 { "" } else { "s" },
                        shift.dx_px,
                        shift.dy_px,
                        if shift.is_confident() {
                            ""
                        } else {
                            ", uncertain estimate"
                        }
                    ),
                );
            }
        }
        if let Some((purpose, rx)) = &self.dialog
            && let Ok(picked) = rx.try_recv()
        {
            let purpose = *purpose;
            self.dialog = None;
            match (purpose, picked) {
                (PickFor::Dataset, Some(path)) => self.open(Source::Path(path)),
                (PickFor::SplitOutput, Some(path)) => {
                    self.split_dialog.out = path.display().to_string();
                }
                (PickFor::Interchange, Some(path)) => {
                    self.interchange.path = path.display().to_string();
                }
                (PickFor::Model, Some(path)) => {
                    self.model.path_input = path.display().to_string();
                    self.use_model(ModelSource::File(path));
                }
                (_, None) => self.message(
                    Level::Info,
                    "Nothing picked (where no file dialog is available, type the path into the \
                     field, or drop a dataset folder on the window)"
                        .into(),
                ),
            }
        }
        self.poll_model();
    }

    fn install(&mut self, doc: Document) {
        // Dropping the old document flushes its autosave and releases its lock.
        self.doc = None;
        let notices = doc.notices.clone();
        let read_only = doc.read_only.clone();
        self.overlay.sigma_px = doc.dataset.meta.default_sigma_px.clamp(1.0, 60.0);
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
        self.view = CanvasView::default();
        self.message(Level::Info, format!("Opened {name} ({frames} frames)"));
        for notice in notices {
            self.message(Level::Warning, notice);
        }
        if let Some(reason) = read_only {
            self.message(Level::Warning, format!("Read-only: {reason}"));
        }
        self.go_to(self.current.0, self.current.1);
    }

    fn on_save_event(&mut self, event: SaveEvent) {
        match event {
            SaveEvent::Saved { key, .. } => {
                if let Some(doc) = &mut self.doc {
                    doc.unsaved.remove(&key);
                }
            }
            SaveEvent::Failed { .. } => {
                self.message(Level::Error, event.to_string());
            }
            SaveEvent::Conflict { ref key, .. } => {
                if let Some(doc) = &mut self.doc
                    && !doc.conflicts.contains(key)
                {
                    doc.conflicts.push(key.clone());
                }
                self.message(Level::Error, event.to_string());
            }
        }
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
            self.open(Source::Path(path));
        }
    }

    fn collect_shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let pressed: Vec<Command> = ctx.input_mut(|i| {
            Command::by_shortcut_specificity()
                .into_iter()
                .filter(|(_, s)| i.consume_shortcut(s))
                .map(|(c, _)| c)
                .collect()
        });
        self.commands.extend(pressed);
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

    // ---- Frames ----

    /// Shows frame `frame` of sequence `seq`; out-of-range indices are ignored.
    pub fn go_to(&mut self, seq: usize, frame: usize) {
        let Some(doc) = &self.doc else { return };
        let Some(sequence) = doc.dataset.sequences.get(seq) else {
            return;
        };
        if frame >= sequence.frames.len() {
            return;
        }
        let key = FrameKey::new(
            sequence.id(),
            sequence.frames.get(frame).map_or("", |f| &f.name),
        );
        if let Some(ann) = self.current_annotation().cloned()
            && let Some(old) = self.current_key()
            && let Some(doc) = &mut self.doc
        {
            doc.session.history(&old).end_interaction(&ann);
        }
        let Some(doc) = &self.doc else { return };
        let Some(sequence) = doc.dataset.sequences.get(seq) else {
            return;
        };
        let mut wish = Vec::new();
        let order = std::iter::once(frame as isize)
            .chain((1..=PREFETCH_AHEAD as isize).map(|d| frame as isize + d))
            .chain((1..=PREFETCH_BEHIND as isize).map(|d| frame as isize - d));
        for i in order {
            if let Ok(i) = usize::try_from(i)
                && let Some(f) = sequence.frames.get(i)
            {
                wish.push(LoadRequest::new(FrameKey::new(sequence.id(), &f.name), f));
            }
        }
        let prefetched = self.loader.get(&key).is_some();
        self.loader.want(wish);
        self.current = (seq, frame);
        self.tools.reset_frame();
        self.proposals = None;
        self.canvas_message = None;
        self.goto_input = (frame + 1).to_string();
        self.switch = Some(SwitchTiming {
            key,
            started: Instant::now(),
            prefetched,
            on_screen_ms: None,
        });
    }

    fn step_frame(&mut self, delta: isize) {
        let Some(doc) = &self.doc else { return };
        let (s, f) = self.current;
        let n = doc.dataset.sequences.get(s).map_or(0, |q| q.frames.len());
        let target = f as isize + delta;
        if target >= 0 && (target as usize) < n {
            self.go_to(s, target as usize);
        } else if target >= n as isize && s + 1 < doc.dataset.sequences.len() {
            self.go_to(s + 1, 0);
        } else if target < 0 && s > 0 {
            let m = doc
                .dataset
                .sequences
                .get(s - 1)
                .map_or(0, |q| q.frames.len());
            self.go_to(s - 1, m.saturating_sub(1));
        }
    }

    fn update_texture(&mut self, ctx: &egui::Context) {
        let Some(key) = self.current_key() else {
            return;
        };
        let up_to_date = self
            .texture
            .as_ref()
            .is_some_and(|t| t.key == key && t.mode == self.mode && t.adjust == self.adjust);
        if up_to_date {
            return;
        }
        let image = match self.loader.get(&key) {
            None => return,
            Some(Err(e)) => {
                if self.canvas_message.as_ref().is_none_or(|m| m.text != e) {
                    self.canvas_error(e);
                }
                return;
            }
            Some(Ok(image)) => image,
        };
        let rgba = render_rgba(&image, self.mode, &self.adjust);
        let size = [image.width as usize, image.height as usize];
        let color = ColorImage::from_rgba_unmultiplied(size, &rgba);
        let options = TextureOptions {
            magnification: egui::TextureFilter::Nearest,
            minification: egui::TextureFilter::Linear,
            ..TextureOptions::default()
        };
        match &mut self.texture {
            Some(t) => {
                t.handle.set(color, options);
                t.key = key.clone();
                t.mode = self.mode;
                t.adjust = self.adjust;
                t.image = image;
            }
            None => {
                let handle = ctx.load_texture("frame", color, options);
                self.texture = Some(FrameTexture {
                    key: key.clone(),
                    mode: self.mode,
                    adjust: self.adjust,
                    handle,
                    image,
                });
            }
        }
        if let Some(switch) = &mut self.switch
            && switch.key == key
            && switch.on_screen_ms.is_none()
        {
            let ms = switch.started.elapsed().as_secs_f64() * 1e3;
            switch.on_screen_ms = Some(ms);
            tracing::info!(
                frame = %key,
                prefetched = switch.prefetched,
                ms,
                "frame on screen"
            );
        }
        ctx.request_repaint();
    }

    fn update_overlay(&mut self, ctx: &egui::Context) {
        if let Some(result) = self.overlay_worker.poll() {
            match result {
                Ok(OverlayImage {
                    revision,
                    width,
                    height,
                    rgba,
                    compute_ms,
                }) => {
                    if self.overlay.shown.as_ref().is_some_and(|s| s.2 == revision) {
                        let image = ColorImage::from_rgba_unmultiplied([width, height], &rgba);
                        match &mut self.overlay.texture {
                            Some(t) => t.set(image, TextureOptions::LINEAR),
                            None => {
                                self.overlay.texture = Some(ctx.load_texture(
                                    "overlay",
                                    image,
                                    TextureOptions::LINEAR,
                                ));
                            }
                        }
                        self.overlay.last_ms = Some(compute_ms);
                        tracing::debug!(ms = compute_ms, "ground-truth overlay computed");
                    }
                }
                Err(e) => self.message(Level::Error, e),
            }
        }
        if !self.overlay.enabled {
            return;
        }
        let (Some(doc), Some(key)) = (&self.doc, self.current_key()) else {
            return;
        };
        let Some(Ok(ann)) = doc.annotations.get(&key) else {
            return;
        };
        // A fingerprint of what the map depends on.
        let seps = ann.certain_seps();
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        use std::hash::{Hash, Hasher};
        for p in &seps {
            p.x.to_bits().hash(&mut hasher);
            p.y.to_bits().hash(&mut hasher);
        }
        self.overlay.sigma_px.to_bits().hash(&mut hasher);
        self.overlay.dragging.hash(&mut hasher);
        let content = hasher.finish();
        if self
            .overlay
            .shown
            .as_ref()
            .is_some_and(|(k, c, _)| *k == key && *c == content)
        {
            return;
        }
        self.overlay.revision += 1;
        let revision = self.overlay.revision;
        self.overlay.shown = Some((key, content, revision));
        self.overlay_worker.request(OverlayRequest {
            revision,
            width: ann.image.width,
            height: ann.image.height,
            seps,
            sigma_px: self.overlay.sigma_px,
            network_downsample: doc.dataset.meta.network_downsample,
            coarse: if self.overlay.dragging { 2 } else { 1 },
        });
    }

    // ---- Edits ----

    /// Applies one tool effect.
    pub(super) fn apply_effect(&mut self, effect: ToolEffect) {
        match effect {
            ToolEffect::Edit(edit) => {
                let closes_polygon = matches!(edit, Edit::AddPolygon { .. });
                if let Some(applied) = self.apply_edit(&edit)
                    && closes_polygon
                    && let Some(id) = applied.new_plant_id()
                {
                    self.tools.polygon_accepted(id);
                }
            }
            ToolEffect::BeginInteraction => self.with_history(|h, ann| h.begin_interaction(ann)),
            ToolEffect::EndInteraction => self.with_history(|h, ann| h.end_interaction(ann)),
            ToolEffect::Select(selection) => self.tools.selection = selection,
            ToolEffect::Message(text) => {
                self.canvas_message = Some(Message {
                    text,
                    level: Level::Info,
                    at: Instant::now(),
                });
            }
        }
    }

    fn with_history(&mut self, f: impl FnOnce(&mut crate::annotate::History, &FrameAnnotation)) {
        let Some(key) = self.current_key() else {
            return;
        };
        let Some(doc) = &mut self.doc else { return };
        let Some(Ok(ann)) = doc.annotations.get(&key) else {
            return;
        };
        f(doc.session.history(&key), ann);
    }

    /// Applies an edit to the frame on screen through its history and hands the result to the
    /// autosave worker; a refusal is shown on the canvas.
    pub(super) fn apply_edit(&mut self, edit: &Edit) -> Option<crate::annotate::Applied> {
        let key = self.current_key()?;
        let doc = self.doc.as_mut()?;
        if let Some(reason) = &doc.read_only {
            let text = format!("Not changed: {reason}");
            self.canvas_error(text);
            return None;
        }
        let ann = match doc.annotations.get_mut(&key) {
            Some(Ok(ann)) => ann,
            Some(Err(e)) => {
                let text =
                    format!("This frame's annotation file did not load, so it is not edited: {e}");
                self.canvas_error(text);
                return None;
            }
            None => return None,
        };
        match doc
            .session
            .history(&key)
            .apply(ann, &doc.dataset.meta, edit)
        {
            Ok(applied) => {
                if applied.changed {
                    if let Some(autosave) = &doc.autosave {
                        autosave.save(&key, ann);
                    }
                    doc.unsaved.insert(key);
                }
                self.canvas_message = None;
                Some(applied)
            }
            Err(e) => {
                let text = format!("Refused: {e}");
                self.canvas_error(text);
                None
            }
        }
    }

    fn undo_redo(&mut self, redo: bool) {
        let Some(key) = self.current_key() else {
            return;
        };
        let Some(doc) = &mut self.doc else { return };
        if doc.read_only.is_some() {
            return;
        }
        let Some(Ok(ann)) = doc.annotations.get_mut(&key) else {
            return;
        };
        let history = doc.session.history(&key);
        let done = if redo {
            history.redo_in_place(ann)
        } else {
            history.undo_in_place(ann)
        };
        if done {
            if let Some(autosave) = &doc.autosave {
                autosave.save(&key, ann);
            }
            doc.unsaved.insert(key);
            let ids: BTreeSet<u64> = ann.plants.iter().map(|p| p.id).collect();
            self.tools.selection.retain(|id| ids.contains(id));
            self.canvas_message = None;
        } else {
            self.canvas_message = Some(Message {
                text: if redo {
                    "Nothing to redo"
                } else {
                    "Nothing to undo"
                }
                .into(),
                level: Level::Info,
                at: Instant::now(),
            });
        }
    }

    /// Resolves a save conflict: keep the user's version (overwrite) or reload from disk.
    pub(super) fn resolve_conflict(&mut self, key: &FrameKey, overwrite: bool) {
        let Some(doc) = &mut self.doc else { return };
        doc.conflicts.retain(|k| k != key);
        let Some(autosave) = &doc.autosave else {
            return;
        };
        if overwrite {
            autosave.overwrite(key);
            return;
        }
        autosave.discard(key);
        let Some(sequence) = doc.dataset.sequence(&key.sequence) else {
            return;
        };
        let Some(frame) = sequence.frame(&key.frame) else {
            return;
        };
        let fingerprint = crate::annotate::Fingerprint::of_file(&frame.annotation)
            .ok()
            .flatten();
        let ann = doc
            .dataset
            .load_annotation(sequence, frame)
            .map_err(|e| e.to_string());
        autosave.loaded(key, fingerprint);
        doc.annotations.insert(key.clone(), ann);
        doc.session.forget(key);
        doc.unsaved.remove(key);
    }

    fn pick_class(&mut self, n: u8) {
        let index = usize::from(n).saturating_sub(1);
        let Some(class) = self.classes().get(index).cloned() else {
            self.canvas_error(format!("This dataset has no class {n}"));
            return;
        };
        self.class_index = index;
        match (class.geometry, self.tools.kind) {
            (GeometryKind::Point, ToolKind::Polygon) => self.tools.set_kind(ToolKind::Point),
            (GeometryKind::Polygon, ToolKind::Point) => self.tools.set_kind(ToolKind::Polygon),
            _ => {}
        }
        if !self.tools.selection.is_empty() {
            let plant_ids: Vec<u64> = self.tools.selection.iter().copied().collect();
            self.apply_edit(&Edit::SetClass {
                plant_ids,
                class: class.name,
            });
        }
    }

    fn set_tool(&mut self, kind: ToolKind) {
        self.tools.set_kind(kind);
        let wanted = match kind {
            ToolKind::Point => GeometryKind::Point,
            ToolKind::Polygon => GeometryKind::Polygon,
            ToolKind::Select => return,
        };
        if self.current_class().is_none_or(|c| c.geometry != wanted)
            && let Some(i) = self.classes().iter().position(|c| c.geometry == wanted)
        {
            self.class_index = i;
        }
    }

    fn toggle_uncertain(&mut self) {
        let Some(ann) = self.current_annotation() else {
            return;
        };
        let selected: Vec<&Plant> = ann
            .plants
            .iter()
            .filter(|p| self.tools.selection.contains(&p.id))
            .collect();
        if selected.is_empty() {
            self.canvas_error("Select plants first (select tool, S) to mark them uncertain".into());
            return;
        }
        let uncertain = !selected.iter().all(|p| p.uncertain);
        let plant_ids = selected.iter().map(|p| p.id).collect();
        self.apply_edit(&Edit::SetUncertain {
            plant_ids,
            uncertain,
        });
    }

    fn copy_from_previous(&mut self) {
        let Some(doc) = &self.doc else { return };
        let (s, f) = self.current;
        if f == 0 {
            self.canvas_error("The first frame of a sequence has no previous frame".into());
            return;
        }
        let (Some(key), Some(prev_key)) = (doc.key(s, f), doc.key(s, f - 1)) else {
            return;
        };
        let Some(Ok(prev)) = doc.annotations.get(&prev_key) else {
            self.canvas_error("The previous frame's annotation did not load".into());
            return;
        };
        let Some(Ok(current)) = doc.annotations.get(&key) else {
            return;
        };
        let prev = prev.clone();
        let current = current.clone();
        let images = (self.loader.get(&prev_key), self.loader.get(&key));
        let (tx, rx) = mpsc::channel();
        let repaint = self.repaint.clone();
        let job_key = key.clone();
        let spawned = std::thread::Builder::new()
            .name("stemmark-copy".to_owned())
            .spawn(move || {
                let shift = match images {
                    (Some(Ok(a)), Some(Ok(b))) if a.size() == b.size() => {
                        let nir_a = a.channel_f32(crate::dataset::Channel::Nir);
                        let nir_b = b.channel_f32(crate::dataset::Channel::Nir);
                        estimate_shift(&nir_a, &nir_b, a.width as usize, a.height as usize)
                    }
                    _ => Shift::NONE,
                };
                let shift = if shift.is_confident() {
                    shift
                } else {
                    Shift::NONE
                };
                let plants = proposals_from_previous(&prev, shift, current.image);
                let plants = without_duplicates(plants, &current, 10.0);
                let _ = tx.send(Proposals {
                    key: job_key,
                    plants,
                    shift,
                });
                repaint.request();
            });
        if spawned.is_ok() {
            self.proposal_job = Some((key, rx));
        }
    }

    /// Accepts proposals: all, or the one at `index`.
    pub(super) fn accept_proposals(&mut self, index: Option<usize>) {
        let current = self.current_key();
        let Some(proposals) = &mut self.proposals else {
            return;
        };
        if current.as_ref() != Some(&proposals.key) {
            self.proposals = None;
            return;
        }
        let plants: Vec<Plant> = match index {
            None => std::mem::take(&mut proposals.plants),
            Some(i) if i < proposals.plants.len() => vec![proposals.plants.remove(i)],
            Some(_) => return,
        };
        if proposals.plants.is_empty() {
            self.proposals = None;
        }
        if !plants.is_empty() {
            self.apply_edit(&Edit::AddPlants(plants));
        }
    }

    /// Applies one command. Every menu, button and key goes through here.
    pub fn run_command(&mut self, command: Command, ctx: &egui::Context) {
        match command {
            Command::OpenDataset => {
                let path = self.path_input.trim();
                if !path.is_empty() {
                    let path = PathBuf::from(path);
                    self.open(Source::Path(path));
                } else {
                    self.pick_path(PickFor::Dataset, true, "Open a dataset folder");
                }
            }
            Command::SaveAs => self.save_as(),
            Command::Import => self.open_interchange(InterchangeMode::Import),
            Command::Export => self.open_interchange(InterchangeMode::Export),
            Command::ExportSplit => self.open_split_dialog(),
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
                self.apply_edit(&Edit::SetStatus(FrameStatus::Done));
            }
            Command::CopyFromPrevious => self.copy_from_previous(),
            Command::AcceptProposals => self.accept_proposals(None),
            Command::DropProposals => self.proposals = None,
            Command::ViewRgb => self.mode = ViewMode::Rgb,
            Command::ViewNir => self.mode = ViewMode::Nir,
            Command::ViewNdvi => self.mode = ViewMode::Ndvi,
            Command::ViewBlend => self.mode = ViewMode::Blend,
            Command::ToggleOverlay => self.overlay.enabled = !self.overlay.enabled,
            Command::RunModelOnFrame => self.run_model_on_frame(),
            Command::RunModelOnSequence => self.run_model_on_sequence(),
            Command::LoadModel => self.load_model(),
            Command::UseBuiltinModel => self.use_builtin_model(),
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
            Command::ShowHelp => self.help_open = !self.help_open,
        }
    }

    /// Opens a native dialog on a background thread; the path it gives goes where `purpose`
    /// says (polled in `poll_background`).
    pub(super) fn pick_path(&mut self, purpose: PickFor, folder: bool, title: &str) {
        if self.dialog.is_some() {
            return;
        }
        let (tx, rx) = mpsc::channel();
        let repaint = self.repaint.clone();
        let title = title.to_owned();
        let spawned = std::thread::Builder::new()
            .name("stemmark-dialog".to_owned())
            .spawn(move || {
                let dialog = rfd::FileDialog::new().set_title(title);
                let picked = if folder {
                    dialog.pick_folder()
                } else {
                    dialog.pick_file()
                };
                let _ = tx.send(picked);
                repaint.request();
            });
        if spawned.is_ok() {
            self.dialog = Some((purpose, rx));
        }
    }

    fn save_as(&mut self) {
        let target = self.save_as_input.trim().to_owned();
        let Some(doc) = &self.doc else { return };
        if target.is_empty() {
            self.message(
                Level::Info,
                "Type the folder to write the dataset into in the field next to Save as…".into(),
            );
            return;
        }
        let result = super::convert::save_as(doc, &PathBuf::from(&target));
        match result {
            Ok(n) => {
                self.message(
                    Level::Info,
                    format!("Wrote {n} frames in stemmark's format into {target}; opening it"),
                );
                self.open(Source::Path(PathBuf::from(target)));
            }
            Err(e) => self.message(Level::Error, e),
        }
    }
}

impl eframe::App for Workbench {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        Workbench::ui(self, ui);
    }
}
