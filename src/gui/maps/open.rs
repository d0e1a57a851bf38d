//! A click on a landmark: the frame that saw it best opened, zoomed and centred on its SEP as
//! review mode's walk does on an error, and that SEP highlighted on the canvas.
//!
//! "Best" is the source SEP nearest to the centre of its image (where the lens distorts least
//! and the plant is whole in the frame); ties go to the first frame by name, then the first SEP.

use egui::{Align2, FontId, Stroke, Vec2};

use crate::annotate::FrameKey;
use crate::geometry::Point;
use crate::landmarks::map::{Landmark, SourceSep};

use super::super::app::Workbench;
use super::super::canvas::Transform;
use super::super::messages::Level;
use super::super::theme;
use super::{Highlight, MapSlot};

/// Zoom (screen points per image pixel) the canvas shows a landmark's SEP at, at least.
const LANDMARK_ZOOM: f32 = 2.0;

/// The source SEP of `landmark` nearest to the centre of its image; `size_of` gives a frame's
/// width and height in pixels when known (else the SEP counts as far from the centre).
pub fn best_source(
    landmark: &Landmark,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Option<&SourceSep> {
    let off_centre = |s: &SourceSep| {
        size_of(&s.frame).map_or(f64::INFINITY, |(w, h)| {
            (s.u_px - f64::from(w) / 2.0).hypot(s.v_px - f64::from(h) / 2.0)
        })
    };
    landmark.sources.iter().min_by(|a, b| {
        off_centre(a)
            .total_cmp(&off_centre(b))
            .then_with(|| a.frame.cmp(&b.frame))
            .then_with(|| a.index.cmp(&b.index))
    })
}

impl Workbench {
    /// Opens the frame that saw landmark `id` of the map in `slot` best, zoomed on its SEP.
    pub(super) fn open_landmark(&mut self, slot: MapSlot, id: u64) {
        self.maps.selected = Some((slot, id));
        let Some(map) = self.map_in(slot) else {
            return;
        };
        let Some(landmark) = map.landmarks.iter().find(|l| l.id == id) else {
            return;
        };
        let sequence_id = map.sequence.clone();
        let found = self.doc.as_ref().and_then(|doc| {
            let seq = doc.dataset.sequences.iter().position(|s| {
                s.id() == sequence_id
                    || s.dir
                        .file_name()
                        .is_some_and(|n| n.to_string_lossy() == sequence_id)
            })?;
            let sequence = doc.dataset.sequences.get(seq)?;
            let size_of = |frame: &str| {
                doc.loaded_annotation(&FrameKey::new(sequence.id(), frame))
                    .map(|a| (a.image.width, a.image.height))
            };
            let source = best_source(landmark, size_of)?;
            let frame = sequence
                .frames
                .iter()
                .position(|f| *f.name == *source.frame)?;
            Some((
                seq,
                frame,
                FrameKey::new(sequence.id(), &source.frame),
                source.u_px,
                source.v_px,
            ))
        });
        let Some((seq, frame, key, u, v)) = found else {
            let why = if landmark.sources.is_empty() {
                "it has no source SEPs (a map read from a CSV file)".to_owned()
            } else {
                format!("the open dataset has no frame of sequence {sequence_id} that saw it")
            };
            self.message(
                Level::Info,
                format!("Cannot open landmark {id} of map {}: {why}", slot.name()),
            );
            return;
        };
        if self.current != (seq, frame) {
            self.go_to(seq, frame);
        }
        self.view
            .zoom_on(egui::pos2(u as f32, v as f32), LANDMARK_ZOOM);
        self.maps.highlight = Some(Highlight {
            key,
            at: Point::new(u, v),
            slot,
            landmark_id: id,
        });
    }
}

/// Paints the SEP of the landmark last clicked in the map view, when its frame is on screen: a
/// double ring with a dark outline and the landmark's name.
pub(in crate::gui) fn paint_highlight(app: &Workbench, painter: &egui::Painter, t: &Transform) {
    let Some(h) = app.maps.highlight.as_ref() else {
        return;
    };
    if app.current_key().as_ref() != Some(&h.key) {
        return;
    }
    let c = t.ui_from_image(h.at);
    for r in [16.0, 22.0] {
        painter.circle_stroke(c, r, Stroke::new(5.0, theme::MARKER_OUTLINE));
        painter.circle_stroke(c, r, Stroke::new(2.5, theme::MAP_HIGHLIGHT));
    }
    let text = format!("map {} landmark {}", h.slot.name(), h.landmark_id);
    let at = c + Vec2::new(26.0, -26.0);
    let font = FontId::proportional(13.0);
    painter.text(
        at + Vec2::splat(1.0),
        Align2::LEFT_BOTTOM,
        &text,
        font.clone(),
        theme::MARKER_OUTLINE,
    );
    painter.text(at, Align2::LEFT_BOTTOM, text, font, theme::MAP_HIGHLIGHT);
}
