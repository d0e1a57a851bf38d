//! The outcomes of the frame on screen, over the image: true positives as diamonds with a line to
//! their SEP, false positives as crosses, false negatives as rings, ignored predictions as small
//! grey diamonds. Shape tells them apart as well as colour, and every mark has a dark outline so
//! it reads on soil and on leaves.

use egui::{Align2, FontId, Pos2, Shape, Stroke, Vec2};

use super::super::app::Workbench;
use super::super::canvas::Transform;
use super::super::theme;
use super::point_of;
use crate::evaluation::Outcome;

/// Zoom (UI points per image pixel) from which predictions carry their score as a label.
const SCORE_LABEL_MIN_ZOOM: f32 = 0.6;

/// Paints the review's outcomes of the frame on screen; nothing when the frame is not in the
/// review.
pub(in crate::gui) fn paint_review(app: &Workbench, painter: &egui::Painter, t: &Transform) {
    let (Some(seq), Some(out)) = (app.sequence_review(), app.review_outcomes()) else {
        return;
    };
    let Some(r) = seq.frames.iter().position(|&f| f == app.current.1) else {
        return;
    };
    let Some(input) = seq.review.frames().get(r) else {
        return;
    };
    let clip = painter.clip_rect().expand(24.0);
    let outline = |w: f32| Stroke::new(w + 2.5, theme::MARKER_OUTLINE);
    let labels = t.zoom >= SCORE_LABEL_MIN_ZOOM;
    for o in out.evaluation.outcomes.iter().filter(|o| o.frame == r) {
        let Some(det) = input.detections.get(o.detection) else {
            continue;
        };
        let c = t.ui_from_image(point_of(det));
        if !clip.contains(c) {
            continue;
        }
        match o.kind {
            Outcome::TruePositive => {
                if let Some(gt) = o.nearest_gt.and_then(|i| input.gt.get(i)) {
                    let g = t.ui_from_image(*gt);
                    painter.line_segment([c, g], outline(2.0));
                    painter.line_segment([c, g], Stroke::new(2.0, theme::REVIEW_TP));
                }
                diamond(painter, c, 8.0, theme::REVIEW_TP);
            }
            Outcome::FalsePositive => cross(painter, c, 7.0, theme::REVIEW_FP),
            Outcome::Ignored => diamond(painter, c, 5.0, theme::REVIEW_IGNORED),
        }
        if labels && o.kind != Outcome::Ignored {
            let text = format!("{:.2}", det.score);
            label(painter, c + Vec2::new(10.0, 6.0), &text, kind_color(o.kind));
        }
    }
    for &(f, i) in &out.evaluation.missed {
        if f != r {
            continue;
        }
        let Some(gt) = input.gt.get(i) else { continue };
        let c = t.ui_from_image(*gt);
        if !clip.contains(c) {
            continue;
        }
        painter.circle_stroke(c, 13.0, outline(3.0));
        painter.circle_stroke(c, 13.0, Stroke::new(3.0, theme::REVIEW_FN));
        if labels {
            label(
                painter,
                c + Vec2::new(15.0, -18.0),
                "missed",
                theme::REVIEW_FN,
            );
        }
    }
}

fn kind_color(kind: Outcome) -> egui::Color32 {
    match kind {
        Outcome::TruePositive => theme::REVIEW_TP,
        Outcome::FalsePositive => theme::REVIEW_FP,
        Outcome::Ignored => theme::REVIEW_IGNORED,
    }
}

fn diamond(painter: &egui::Painter, c: Pos2, r: f32, color: egui::Color32) {
    let points = vec![
        c + Vec2::new(0.0, -r),
        c + Vec2::new(r, 0.0),
        c + Vec2::new(0.0, r),
        c + Vec2::new(-r, 0.0),
    ];
    painter.add(Shape::closed_line(
        points.clone(),
        Stroke::new(4.5, theme::MARKER_OUTLINE),
    ));
    painter.add(Shape::closed_line(points, Stroke::new(2.0, color)));
}

fn cross(painter: &egui::Painter, c: Pos2, r: f32, color: egui::Color32) {
    for (a, b) in [
        (c + Vec2::new(-r, -r), c + Vec2::new(r, r)),
        (c + Vec2::new(-r, r), c + Vec2::new(r, -r)),
    ] {
        painter.line_segment([a, b], Stroke::new(5.5, theme::MARKER_OUTLINE));
        painter.line_segment([a, b], Stroke::new(3.0, color));
    }
}

fn label(painter: &egui::Painter, at: Pos2, text: &str, color: egui::Color32) {
    let font = FontId::proportional(12.0);
    painter.text(
        at + Vec2::splat(1.0),
        Align2::LEFT_TOP,
        text,
        font.clone(),
        theme::MARKER_OUTLINE,
    );
    painter.text(at, Align2::LEFT_TOP, text, font, color);
}
