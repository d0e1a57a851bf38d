//! The error gallery: a crop around every false positive and false negative of the sequence on
//! screen, false positives by score (highest first) and then false negatives, each with its
//! frame, score and distance. A click opens the frame zoomed on the error; Next and Previous
//! error walk through them. A high-scored false positive far from any annotation is flagged as
//! a possibly missed annotation, which Accept prediction takes as an SEP.
//!
//! Crops are cut in a job (one decode per frame) and kept by (frame, position) while the
//! sequence stays on screen, so moving a slider only cuts the crops of errors not seen before;
//! each crop becomes a texture when it comes in, after the panels are drawn, so that drawing the
//! window only reads the state.

use std::collections::{HashMap, HashSet};
use std::sync::mpsc;

use egui::{ColorImage, RichText, TextureHandle, TextureOptions};

use super::super::actions::Action;
use super::super::actions::JobKey;
use super::super::app::Workbench;
use super::super::jobs::JobProgress;
use super::super::messages::Level;
use super::super::theme;
use super::super::view::Adjust;
use super::ReviewDone;
use super::{ErrorRef, ReviewAction};
use crate::dataset::{Frame, load_frame_image};
use crate::geometry::Point;

/// Side of a crop in full-resolution pixels.
pub const CROP_PX: usize = 72;
/// Side of a crop on screen, in UI points.
const CELL: f32 = 108.0;
/// Height of a row: the crop and its two caption lines.
const ROW: f32 = CELL + 40.0;
/// A false positive at least this sure and this far from every annotation (in thresholds) may be
/// a plant the annotator missed.
const MAYBE_MISSED_SCORE: f64 = 0.5;
const MAYBE_MISSED_DISTANCES: f64 = 2.0;

/// Where a crop was cut: the frame (index in the sequence) and the error's pixel.
type CropKey = (usize, i64, i64);

fn crop_key(e: &ErrorRef) -> CropKey {
    (e.frame, e.at.x.round() as i64, e.at.y.round() as i64)
}

/// The gallery's state.
#[derive(Default)]
pub struct Gallery {
    pub open: bool,
    /// Where the window was last drawn.
    pub window: Option<egui::Rect>,
    /// Crops of the sequence `sequence`, by where they were cut, as textures (uploaded when
    /// they come in, after the panels are drawn).
    crops: HashMap<CropKey, TextureHandle>,
    sequence: Option<(usize, u64)>,
    /// Crops asked for and not answered yet.
    pending: HashSet<CropKey>,
    results: Option<mpsc::Receiver<(CropKey, ColorImage)>>,
}

impl Gallery {
    /// Forgets the crops (the job that cuts them is forgotten by the caller, or stops at its
    /// next crop, which has nowhere to go).
    pub fn forget(&mut self) {
        *self = Self {
            open: self.open,
            ..Self::default()
        };
    }

    /// Whether every crop asked for is cut.
    pub fn is_complete(&self) -> bool {
        self.pending.is_empty()
    }

    pub fn crop_count(&self) -> usize {
        self.crops.len()
    }
}

/// Whether a false positive may be a missed annotation.
pub fn maybe_missed(e: &ErrorRef, threshold_px: f64) -> bool {
    e.score.is_some_and(|s| s >= MAYBE_MISSED_SCORE)
        && e.distance_px
            .is_none_or(|d| d > MAYBE_MISSED_DISTANCES * threshold_px)
}

/// Cuts a crop of `CROP_PX` around `at` from an image, RGB scaled by the image's range; pixels
/// outside the image are [`theme::GALLERY_OUTSIDE`].
fn cut(image: &crate::dataset::FrameImage, at: Point) -> ColorImage {
    let lut = Adjust::default().lut(image.max_value());
    let look = |v: u16| lut.get(usize::from(v)).copied().unwrap_or(255);
    let (w, h) = (image.width as i64, image.height as i64);
    let half = (CROP_PX / 2) as i64;
    let (cx, cy) = (at.x.floor() as i64, at.y.floor() as i64);
    let mut pixels = Vec::with_capacity(CROP_PX * CROP_PX);
    for y in cy - half..cy - half + CROP_PX as i64 {
        for x in cx - half..cx - half + CROP_PX as i64 {
            let inside = (0..w).contains(&x) && (0..h).contains(&y);
            let rgb = inside
                .then(|| {
                    let i = ((y * w + x) * 3) as usize;
                    image.rgb.get(i..i + 3)
                })
                .flatten();
            pixels.push(match rgb {
                Some(c) => egui::Color32::from_rgb(look(c[0]), look(c[1]), look(c[2])),
                None => theme::GALLERY_OUTSIDE,
            });
        }
    }
    ColorImage::new([CROP_PX, CROP_PX], pixels)
}

impl Workbench {
    /// Asks for the crops of the errors that have none, in a job, and collects finished ones
    /// as textures.
    pub(super) fn update_gallery(&mut self, ctx: &egui::Context) {
        if let Some(rx) = &self.review.gallery.results {
            while let Ok((key, image)) = rx.try_recv() {
                self.review.gallery.pending.remove(&key);
                let texture = ctx.load_texture(
                    format!("gallery-{}-{}-{}", key.0, key.1, key.2),
                    image,
                    TextureOptions::NEAREST,
                );
                self.review.gallery.crops.insert(key, texture);
            }
        }
        if !(self.review.open && self.review.gallery.open) {
            return;
        }
        let Some(doc) = &self.doc else { return };
        let sequence = (self.current.0, doc.revision());
        if self.review.gallery.sequence.map(|s| s.0) != Some(sequence.0) {
            self.review.gallery.forget();
            self.jobs.forget(|key| *key == JobKey::Gallery);
            self.review.gallery.sequence = Some(sequence);
        }
        if self.jobs.is_running(JobKey::Gallery) {
            return;
        }
        let missing: Vec<ErrorRef> = self
            .review_errors()
            .into_iter()
            .filter(|e| !self.review.gallery.crops.contains_key(&crop_key(e)))
            .collect();
        if missing.is_empty() {
            return;
        }
        let Some(seq) = doc.dataset.sequences.get(self.current.0) else {
            return;
        };
        let mut by_frame: HashMap<usize, (Frame, Vec<ErrorRef>)> = HashMap::new();
        for e in &missing {
            if let Some(frame) = seq.frames.get(e.frame) {
                by_frame
                    .entry(e.frame)
                    .or_insert_with(|| (frame.clone(), Vec::new()))
                    .1
                    .push(*e);
            }
        }
        let mut work: Vec<(Frame, Vec<ErrorRef>)> = by_frame.into_values().collect();
        work.sort_by_key(|(_, errors)| errors.first().map(|e| e.frame));
        let (tx, rx) = mpsc::channel();
        let total = work.len();
        let work = move |progress: &JobProgress| {
            for (done, (frame, errors)) in work.into_iter().enumerate() {
                if progress.is_cancelled() {
                    return;
                }
                progress.set(done, total);
                let image = match load_frame_image(&frame) {
                    Ok(image) => image,
                    Err(e) => {
                        tracing::warn!("error gallery: {e}");
                        continue;
                    }
                };
                for e in errors {
                    if tx.send((crop_key(&e), cut(&image, e.at))).is_err() {
                        return;
                    }
                }
            }
        };
        let job = self
            .jobs
            .spawn(JobKey::Gallery, "Error gallery", work, |outcome| {
                ReviewDone::Gallery(outcome).into()
            });
        match job {
            Ok(()) => {
                self.review.gallery.pending = missing.iter().map(crop_key).collect();
                self.review.gallery.results = Some(rx);
            }
            Err(e) => self.message(Level::Error, e),
        }
    }

    /// The gallery's job cut every crop it was asked for (they came in as it cut them).
    pub(super) fn gallery_done(&mut self, outcome: Result<(), String>) {
        match outcome {
            Err(e) => self.message(Level::Error, format!("Error gallery: {e}")),
            Ok(()) => {
                self.review.gallery.results = None;
                self.review.gallery.pending.clear();
            }
        }
    }
}

/// The gallery window: it reads the state and pushes what a click asks for into `out`.
pub(in crate::gui) fn gallery_window(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    if !(app.review.open && app.review.gallery.open) {
        return;
    }
    let errors = app.review_errors();
    let threshold = app.review.threshold_px;
    let mut open = true;
    let mut clicked = None;
    let mut window = egui::Window::new("Error gallery")
        .open(&mut open)
        .default_size([760.0, 560.0])
        .vscroll(false);
    let last = app.review.gallery.window;
    if let Some(pos) = app.step_aside(ui.ctx(), last, out) {
        window = window.current_pos(pos);
    }
    let shown = window.show(ui.ctx(), |ui| {
        let fp = errors.iter().filter(|e| e.score.is_some()).count();
        ui.horizontal_wrapped(|ui| {
            ui.label(format!(
                "{fp} false positives (best scored first), then {} false negatives",
                errors.len() - fp
            ));
            if let Some(progress) = app.jobs.progress(JobKey::Gallery) {
                ui.spinner();
                let (done, total) = progress.done_total();
                ui.label(format!("cutting crops: frame {done} of {total}"));
            }
        });
        ui.label(
            RichText::new(
                "Click a crop to open it; [ and ] walk through them; A accepts a flagged one",
            )
            .weak(),
        );
        let per_row = ((ui.available_width() / (CELL + 8.0)).floor() as usize).max(1);
        let rows = errors.len().div_ceil(per_row);
        let names: Vec<String> = app
            .document()
            .and_then(|d| d.dataset.sequences.get(app.current.0))
            .map(|s| s.frames.iter().map(|f| f.name.clone()).collect())
            .unwrap_or_default();
        egui::ScrollArea::vertical()
            .id_salt("gallery_rows")
            .auto_shrink([false, false])
            .show_rows(ui, ROW, rows, |ui, range| {
                for row in range {
                    ui.horizontal(|ui| {
                        for i in row * per_row..((row + 1) * per_row).min(errors.len()) {
                            let Some(e) = errors.get(i) else { continue };
                            let selected = app.review.walk == Some(i);
                            let name = names.get(e.frame).map_or("", String::as_str);
                            if cell(&app.review.gallery, ui, e, name, selected, threshold) {
                                clicked = Some(i);
                            }
                        }
                    });
                }
            });
    });
    let rect = shown.map(|s| s.response.rect);
    if rect != app.review.gallery.window {
        out.push(Action::Review(ReviewAction::GalleryShown(rect)));
    }
    if !open {
        out.push(Action::Review(ReviewAction::CloseGallery));
    }
    if let Some(i) = clicked {
        out.push(Action::GoToError(i));
    }
}

/// What a crop is called for screen readers (and the tests): its kind, frame and position.
pub fn gallery_label(e: &ErrorRef) -> String {
    let kind = if e.score.is_some() {
        "False positive"
    } else {
        "False negative"
    };
    format!(
        "{kind} in frame {} at ({:.0}, {:.0})",
        e.frame + 1,
        e.at.x,
        e.at.y
    )
}

/// One crop with its caption; true when clicked.
fn cell(
    gallery: &Gallery,
    ui: &mut egui::Ui,
    e: &ErrorRef,
    frame_name: &str,
    selected: bool,
    threshold: f64,
) -> bool {
    let texture = gallery.crops.get(&crop_key(e)).map(TextureHandle::id);
    let (color, kind) = match e.score {
        Some(_) => (theme::REVIEW_FP, "FP"),
        None => (theme::REVIEW_FN, "FN"),
    };
    let response = ui
        .vertical(|ui| {
            ui.set_width(CELL);
            let (rect, response) =
                ui.allocate_exact_size(egui::vec2(CELL, CELL), egui::Sense::click());
            let name = gallery_label(e);
            response
                .widget_info(|| egui::WidgetInfo::labeled(egui::Role::Button, true, name.clone()));
            match texture {
                Some(id) => {
                    ui.painter().image(
                        id,
                        rect,
                        egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                        egui::Color32::WHITE,
                    );
                }
                None => {
                    ui.painter().rect_filled(rect, 0.0, theme::GALLERY_OUTSIDE);
                }
            }
            let stroke_width = if selected { 4.0 } else { 2.0 };
            ui.painter().rect_stroke(
                rect,
                0.0,
                egui::Stroke::new(
                    stroke_width,
                    if selected { theme::SELECTION } else { color },
                ),
                egui::StrokeKind::Inside,
            );
            let c = rect.center();
            ui.painter()
                .circle_stroke(c, 9.0, egui::Stroke::new(2.0, color));
            ui.label(RichText::new(format!("{} {frame_name}", e.frame + 1)).small());
            let caption = match (e.score, e.distance_px) {
                (Some(s), Some(d)) => format!("{kind} {s:.2} · {d:.0} px"),
                (Some(s), None) => format!("{kind} {s:.2}"),
                _ => kind.to_owned(),
            };
            let text = if maybe_missed(e, threshold) {
                RichText::new(format!("{caption} · maybe missed"))
                    .small()
                    .strong()
                    .color(color)
            } else {
                RichText::new(caption).small().color(color)
            };
            ui.label(text);
            response
        })
        .inner;
    response.clicked()
}
