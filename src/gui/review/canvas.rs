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
    paint_comparison(app, painter, t, labels);
}

/// With a comparison, the errors of the frame on screen that only one set makes: B's alone as
/// squares (a missed SEP large, a false positive small), A's alone tagged "A only".
fn paint_comparison(app: &Workbench, painter: &egui::Painter, t: &Transform, labels: bool) {
    let (Some(c), Some(seq_a)) = (app.comparison(), app.sequence_review()) else {
        return;
    };
    let Some(d) = c.frames.get(&app.current.1) else {
        return;
    };
    let frame = app.current.1;
    let (Some(a), Some(b)) = (
        frame_input(seq_a, frame),
        c.sequence.as_ref().and_then(|s| frame_input(s, frame)),
    ) else {
        return;
    };
    let clip = painter.clip_rect().expand(24.0);
    let color = theme::REVIEW_ONLY_B;
    for gt in d.missed_only_by_b.iter().filter_map(|&i| a.gt.get(i)) {
        let c = t.ui_from_image(*gt);
        if clip.contains(c) {
            square(painter, c, 12.0, color);
            if labels {
                label(painter, c + Vec2::new(15.0, 6.0), "B misses", color);
            }
        }
    }
    for det in d
        .false_only_in_b
        .iter()
        .filter_map(|&i| b.detections.get(i))
    {
        let c = t.ui_from_image(point_of(det));
        if clip.contains(c) {
            square(painter, c, 6.0, color);
            if labels {
                let text = format!("B {:.2}", det.score);
                label(painter, c + Vec2::new(10.0, 6.0), &text, color);
            }
        }
    }
    if !labels {
        return;
    }
    let only_a = d
        .missed_only_by_a
        .iter()
        .filter_map(|&i| a.gt.get(i).copied())
        .chain(
            d.false_only_in_a
                .iter()
                .filter_map(|&i| a.detections.get(i).map(point_of)),
        );
    for p in only_a {
        let c = t.ui_from_image(p);
        if clip.contains(c) {
            label(
                painter,
                c + Vec2::new(10.0, -20.0),
                "A only",
                theme::INFO_TEXT,
            );
        }
    }
}

/// The evaluation input of a frame (index in the sequence) of a ranked sequence.
fn frame_input(
    seq: &super::SequenceReview,
    frame: usize,
) -> Option<&crate::evaluation::FrameInput> {
    let r = seq.frames.iter().position(|&f| f == frame)?;
    seq.review.frames().get(r)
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

fn square(painter: &egui::Painter, c: Pos2, r: f32, color: egui::Color32) {
    let rect = egui::Rect::from_center_size(c, Vec2::splat(2.0 * r));
    painter.rect_stroke(
        rect,
        0.0,
        Stroke::new(4.5, theme::MARKER_OUTLINE),
        egui::StrokeKind::Middle,
    );
    painter.rect_stroke(rect, 0.0, Stroke::new(2.0, color), egui::StrokeKind::Middle);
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
