//! The frame on screen: switching frames (with prefetch of the neighbours), its texture in the
//! chosen view, and the texture of the ground-truth overlay computed by the overlay worker.

use std::time::Instant;

use egui::{ColorImage, TextureOptions};

use crate::annotate::FrameKey;

use super::app::{FrameTexture, SwitchTiming, Workbench};
use super::loader::LoadRequest;
use super::messages::Level;
use super::overlay::{OverlayImage, OverlayRequest};
use super::view::{fit_texture, render_rgba};

/// How many frames ahead and behind the loader prefetches.
const PREFETCH_AHEAD: usize = 2;
const PREFETCH_BEHIND: usize = 1;

impl Workbench {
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
        if let Some(old) = self.current_key()
            && let Some(doc) = &mut self.doc
        {
            doc.end_interaction(&old);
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
        // A file another program changed while it was off screen is offered for reload now.
        doc.check_on_disk(&key);
        let frame_files = sequence.frames.get(frame).cloned();
        self.loader.want(wish);
        if let Some(files) = &frame_files {
            self.recheck_images(&key, files);
        }
        let prefetched = self.loader.get(&key).is_some();
        self.current = (seq, frame);
        self.tools.reset_frame();
        self.proposals = None;
        self.messages.clear_canvas();
        self.inputs.goto = (frame + 1).to_string();
        self.switch = Some(SwitchTiming {
            key,
            started: Instant::now(),
            prefetched,
            on_screen_ms: None,
        });
    }

    /// When the image files of frame `key` differ from those its decoded image (or a model's
    /// prediction) came from — another program replaced them —, forgets the image and every
    /// model's prediction of the frame, decodes it again and says so. Returns whether they had
    /// changed. Called when a frame is shown, before the model runs on it, and about once a
    /// second for the frame on screen (two file stats).
    pub(super) fn recheck_images(&mut self, key: &FrameKey, frame: &crate::dataset::Frame) -> bool {
        let held = self.loader.stamp(key);
        let predicted = self
            .model
            .predictions_of_frame(key)
            .filter_map(|p| p.input.clone())
            .collect::<Vec<_>>();
        if held.is_none() && predicted.is_empty() {
            return false;
        }
        let now = crate::predictions::cache::InputStamp::of(frame).ok();
        let changed = |stamp: &crate::predictions::cache::InputStamp| now.as_ref() != Some(stamp);
        let image_changed = held.as_ref().is_some_and(changed);
        let prediction_changed = predicted.iter().any(changed);
        if !image_changed && !prediction_changed {
            return false;
        }
        if image_changed {
            self.loader.reload(key);
            if self.texture.as_ref().is_some_and(|t| &t.key == key) {
                self.texture = None;
            }
        }
        let dropped = if prediction_changed {
            self.model.forget_frame(key);
            "; its prediction was dropped (R runs the model on it again)"
        } else {
            ""
        };
        self.message(
            Level::Info,
            format!(
                "The images of {key} changed on disk: shown as they are now{dropped} ({})",
                frame.rgb.display()
            ),
        );
        true
    }

    pub(super) fn step_frame(&mut self, delta: isize) {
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

    pub(super) fn update_texture(&mut self, ctx: &egui::Context) {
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
                if self.messages.canvas().is_none_or(|m| m.text != e) {
                    self.canvas_error(e);
                }
                return;
            }
            Some(Ok(image)) => image,
        };
        let rgba = render_rgba(&image, self.mode, &self.adjust);
        let size = [image.width as usize, image.height as usize];
        let max_side = ctx.input(|i| i.max_texture_side);
        let color = fit_texture(ColorImage::from_rgba_unmultiplied(size, &rgba), max_side);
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

    pub(super) fn update_overlay(&mut self, ctx: &egui::Context) {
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
                        let image = fit_texture(
                            ColorImage::from_rgba_unmultiplied([width, height], &rgba),
                            ctx.input(|i| i.max_texture_side),
                        );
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
        let Some(ann) = doc.loaded_annotation(&key) else {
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
}
