//! Review mode's map under the outcomes: the predicted likelihood map of the source reviewed, the
//! ground truth of the frame's annotations or their difference ([`MapChoice`]), asked of the
//! map thread ([`MapWorker`]) whenever the frame, the source, the choice or (for the ground
//! truth) the annotations change, and drawn with the model overlay's opacity and a legend. The
//! model's own likelihood overlay is what "Prediction" shows for the model in use.

use egui::{ColorImage, Pos2, Rect, RichText, TextureHandle, TextureOptions};

use crate::annotate::FrameKey;
use crate::geometry::Point;

use super::super::actions::{Action, Setting};
use super::super::app::Workbench;
use super::super::canvas::Transform;
use super::super::messages::Level;
use super::super::theme;
use super::super::view::ViewMode;
use super::maps::{MapChoice, MapRequest, MapWorker, PredictedMap, ReviewMap, difference_colour};
use super::{ReviewAction, SourceChoice};

/// What a map is of: when any of it changes, the map is asked for again.
#[derive(Clone, Debug, PartialEq)]
struct MapKey {
    frame: FrameKey,
    source: SourceChoice,
    source_revision: u64,
    choice: MapChoice,
    /// The annotations' revision, for the maps that depend on them (0 otherwise).
    annotations_revision: u64,
    sigma_bits: u64,
}

/// The review map's state.
#[derive(Default)]
pub struct ReviewMaps {
    pub choice: MapChoice,
    /// Started on the first request.
    worker: Option<MapWorker>,
    revision: u64,
    /// The newest request and its revision.
    wanted: Option<(MapKey, u64)>,
    /// The map in the texture and what it is of.
    shown: Option<(MapKey, ReviewMap)>,
    texture: Option<TextureHandle>,
    /// Why the newest request has no map.
    error: Option<(MapKey, String)>,
}

impl ReviewMaps {
    /// Forgets the maps of the dataset that was open (the choice stays).
    pub fn forget(&mut self) {
        self.wanted = None;
        self.shown = None;
        self.error = None;
    }

    /// Whether the map thread has the newest request in hand.
    fn is_pending(&self) -> bool {
        self.wanted.as_ref().is_some_and(|(key, _)| {
            self.shown.as_ref().is_none_or(|(k, _)| k != key)
                && self.error.as_ref().is_none_or(|(k, _)| k != key)
        })
    }
}

impl Workbench {
    // ---- Queries (also used by the tests) ----

    /// The map review mode draws on the frame on screen, once rendered for what is on screen now
    /// (frame, source, choice, annotations).
    pub fn review_map(&self) -> Option<&ReviewMap> {
        let (wanted, _) = self.review.maps.wanted.as_ref()?;
        let (key, map) = self.review.maps.shown.as_ref()?;
        (key == wanted).then_some(map)
    }

    /// Why the frame on screen has no review map (a refusal), when it has none.
    pub fn review_map_error(&self) -> Option<&str> {
        let (wanted, _) = self.review.maps.wanted.as_ref()?;
        let (key, text) = self.review.maps.error.as_ref()?;
        (key == wanted).then_some(text.as_str())
    }

    /// Chooses the review's map, as the review panel does.
    pub fn set_review_map(&mut self, choice: MapChoice) {
        self.review.maps.choice = choice;
    }

    /// Review mode on, and the next map of [`MapChoice::ALL`] under the outcomes.
    pub(in crate::gui) fn next_review_map(&mut self) {
        self.review.open = true;
        let all = MapChoice::ALL;
        let at = all.iter().position(|&c| c == self.review.maps.choice);
        let next = at.map_or(0, |i| (i + 1) % all.len());
        if let Some(&c) = all.get(next) {
            self.review.maps.choice = c;
        }
    }

    /// The map chosen in the review panel.
    pub fn review_map_choice(&self) -> MapChoice {
        self.review.maps.choice
    }

    // ---- Keeping it current ----

    /// The request for the map of the frame on screen; `None` when there is nothing to draw
    /// (review mode off, no map chosen, no prediction of the frame, its annotation not loaded,
    /// or the model's own overlay shows it).
    fn review_map_request(&self) -> Option<(MapKey, MapRequest)> {
        let choice = self.review.maps.choice;
        let source = self.review.source;
        if !self.review.open
            || choice == MapChoice::Off
            || (source == SourceChoice::Model && choice == MapChoice::Prediction)
        {
            return None;
        }
        let doc = self.doc.as_ref()?;
        let frame = self.current_key()?;
        let annotation = doc.loaded_annotation(&frame)?;
        let (predicted, downsample, source_revision) = match source {
            SourceChoice::Model => {
                let prediction = self.model.prediction(&frame)?.clone();
                let k = f64::from(prediction.downsample);
                (PredictedMap::Model(prediction), k, self.model.revision())
            }
            SourceChoice::Folder(i) => {
                let map = self.review.folders.get(i)?.maps.get(&frame)?;
                let predicted = match &map.path {
                    Some(path) => PredictedMap::File(path.clone()),
                    None => PredictedMap::Missing,
                };
                (predicted, map.downsample, i as u64)
            }
        };
        let sigma_px = doc.dataset.meta.default_sigma_px;
        let key = MapKey {
            frame,
            source,
            source_revision,
            choice,
            annotations_revision: if choice == MapChoice::Prediction {
                0
            } else {
                doc.revision()
            },
            sigma_bits: sigma_px.to_bits(),
        };
        let request = MapRequest {
            revision: 0,
            choice,
            predicted,
            downsample,
            frame_size: (annotation.image.width, annotation.image.height),
            seps: annotation.certain_seps(),
            sigma_px,
            network_downsample: doc.dataset.meta.network_downsample,
        };
        Some((key, request))
    }

    /// Takes the map thread's answer and asks for the map of what is on screen when it changed.
    /// Called once per UI frame, after the actions.
    pub(in crate::gui) fn update_review_map(&mut self, ctx: &egui::Context) {
        self.poll_review_map(ctx);
        let Some((key, mut request)) = self.review_map_request() else {
            self.review.maps.wanted = None;
            return;
        };
        if self
            .review
            .maps
            .wanted
            .as_ref()
            .is_some_and(|(k, _)| *k == key)
        {
            return;
        }
        if self.review.maps.worker.is_none() {
            match MapWorker::spawn(self.repaint.clone()) {
                Ok(worker) => self.review.maps.worker = Some(worker),
                Err(e) => {
                    self.review.maps.wanted = Some((key, 0));
                    self.message(Level::Error, format!("Cannot start the map thread: {e}"));
                    return;
                }
            }
        }
        let maps = &mut self.review.maps;
        maps.revision += 1;
        request.revision = maps.revision;
        let sent = maps.worker.as_ref().is_some_and(|w| w.request(request));
        if !sent {
            // The thread ended (it panicked): the next frame starts another.
            maps.worker = None;
            return;
        }
        maps.wanted = Some((key, maps.revision));
    }

    fn poll_review_map(&mut self, ctx: &egui::Context) {
        let Some((revision, result)) = self.review.maps.worker.as_ref().and_then(MapWorker::poll)
        else {
            return;
        };
        let maps = &mut self.review.maps;
        let Some((key, wanted)) = maps.wanted.clone() else {
            return;
        };
        if revision != wanted {
            return;
        }
        match result {
            Ok(map) => {
                let size = [map.width, map.height];
                if map.rgba.len() != map.width * map.height * 4 {
                    return;
                }
                let image = crate::gui::view::fit_texture(
                    ColorImage::from_rgba_unmultiplied(size, &map.rgba),
                    ctx.input(|i| i.max_texture_side),
                );
                let options = TextureOptions {
                    magnification: egui::TextureFilter::Nearest,
                    minification: egui::TextureFilter::Linear,
                    ..TextureOptions::default()
                };
                match &mut maps.texture {
                    Some(texture) => texture.set(image, options),
                    None => maps.texture = Some(ctx.load_texture("review-map", image, options)),
                }
                maps.shown = Some((key, map));
                maps.error = None;
            }
            Err(text) => {
                tracing::debug!("no review map: {text}");
                maps.error = Some((key, text));
            }
        }
    }
}

/// Paints the review's map of the frame on screen and its legend. Returns whether review mode
/// takes the place of the model's likelihood overlay (which is then not drawn): always in review
/// mode, except for the prediction of the model in use, which is that overlay.
pub(in crate::gui) fn paint_review_map(
    app: &Workbench,
    painter: &egui::Painter,
    t: &Transform,
) -> bool {
    let maps = &app.review.maps;
    if !app.review.open
        || (app.review.source == SourceChoice::Model && maps.choice == MapChoice::Prediction)
    {
        return false;
    }
    if !app.model.show || app.model.opacity <= 0.0 || app.review_map_error().is_some() {
        return true;
    }
    let (Some((key, map)), Some(texture), Some(frame)) =
        (&maps.shown, &maps.texture, app.current_key())
    else {
        return true;
    };
    // While a new map renders, the previous one of the same frame and choice stays.
    if key.frame != frame || key.choice != maps.choice || key.source != app.review.source {
        return true;
    }
    let k = map.downsample;
    let rect = Rect::from_min_max(
        t.ui_from_image(Point::new(0.0, 0.0)),
        t.ui_from_image(Point::new(map.width as f64 * k, map.height as f64 * k)),
    );
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    let alpha = (app.model.opacity.clamp(0.0, 1.0) * 255.0).round() as u8;
    painter.image(
        texture.id(),
        rect,
        uv,
        egui::Color32::from_white_alpha(alpha),
    );
    let raise = if app.mode == ViewMode::Ndvi {
        64.0
    } else {
        0.0
    };
    legend(painter, painter.clip_rect(), raise, map.choice, app);
    true
}

/// The colour bar of the map on screen, bottom right of the canvas.
fn legend(painter: &egui::Painter, rect: Rect, raise: f32, choice: MapChoice, app: &Workbench) {
    if choice == MapChoice::Difference {
        crate::gui::panels::colour_bar_legend(
            painter,
            rect,
            raise,
            |t| {
                let [r, g, b, _] = difference_colour(2.0 * t - 1.0);
                [r, g, b]
            },
            &[(0.0, "−1"), (0.5, "0"), (1.0, "+1")],
            "Prediction − ground truth (transparent at 0)",
        );
        return;
    }
    let title = match choice {
        MapChoice::GroundTruth => format!(
            "Ground-truth likelihood, σ = {} px (transparent at 0)",
            app.document()
                .map_or(0.0, |d| d.dataset.meta.default_sigma_px)
        ),
        _ => "Predicted likelihood (transparent at 0)".to_owned(),
    };
    super::super::predict::likelihood_legend(painter, rect, raise, &title, 1.0);
}

/// The map controls of the review panel: the choice, the opacity and what the map is.
pub(super) fn maps_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let sigma_px = app
        .document()
        .map_or(0.0, |d| d.dataset.meta.default_sigma_px);
    let mut choice = app.review.maps.choice;
    ui.horizontal(|ui| {
        let label = ui.label("Map");
        egui::ComboBox::from_id_salt("review_map")
            .selected_text(choice.label(sigma_px))
            .width(230.0)
            .show_ui(ui, |ui| {
                for c in MapChoice::ALL {
                    ui.selectable_value(&mut choice, c, c.label(sigma_px));
                }
            })
            .response
            .labelled_by(label.id)
            .on_hover_text(
                "The map under the outcomes: the predicted likelihood, the ground truth of the \
                 frame's annotations at the dataset's σ and the map's size, or their difference",
            );
    });
    if choice != app.review.maps.choice {
        out.push(Action::Review(ReviewAction::Map(choice)));
    }
    let mut opacity = app.model.opacity;
    if ui
        .add(egui::Slider::new(&mut opacity, 0.0..=1.0).text("Map opacity"))
        .changed()
    {
        // The model overlay's opacity, which the side panel sets too.
        out.push(Action::Set(Setting::ModelOverlay {
            opacity,
            fit_colours: app.model.fit_colours,
        }));
    }
    if choice == MapChoice::Off {
        return;
    }
    if let Some(text) = app.review_map_error() {
        ui.label(RichText::new(text).color(theme::ERROR_TEXT));
    } else if let Some(map) = app.review_map() {
        ui.label(
            RichText::new(format!(
                "{}×{} at 1/{}, from {}",
                map.width, map.height, map.downsample, map.source
            ))
            .weak(),
        );
    } else if app.review.maps.is_pending() {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label("Rendering the map…");
        });
    } else if !(app.review.source == SourceChoice::Model && choice == MapChoice::Prediction) {
        ui.label(RichText::new("No predicted map of this frame").weak());
    }
}
