//! From prediction to annotation, and the walk through the errors: accepting the walked or the
//! nearest prediction, all of a frame, or offering them as proposals; each accepted SEP is an
//! ordinary point annotation with its undo step.

use crate::annotate::{Edit, FrameKey};
use crate::dataset::{GeometryKind, ScoredSep};
use crate::geometry::Point;

use super::super::app::{Proposals, Workbench};
use super::super::messages::Level;
use super::point_of;

impl Workbench {
    /// The class accepted predictions get: the current class when it is a point class, else
    /// the first point class.
    fn accepted_class(&self) -> Option<String> {
        let classes = self.classes();
        classes
            .get(self.class_index)
            .filter(|c| c.geometry == GeometryKind::Point)
            .or_else(|| classes.iter().find(|c| c.geometry == GeometryKind::Point))
            .map(|c| c.name.clone())
    }

    /// Predictions of the frame on screen above the cut-off that no annotated SEP within the
    /// threshold explains: candidates for missed annotations, best first.
    fn unexplained_predictions(&self) -> Vec<ScoredSep> {
        let (Some(key), Some(annotation)) = (self.current_key(), self.current_annotation()) else {
            return Vec::new();
        };
        let Some(mut seps) = self.review_seps(&key) else {
            return Vec::new();
        };
        let annotated: Vec<Point> = annotation
            .plants
            .iter()
            .map(crate::dataset::Plant::sep_point)
            .collect();
        let t = self.review.threshold_px;
        seps.retain(|s| {
            s.score >= self.review.min_score
                && annotated
                    .iter()
                    .all(|a| a.distance_squared(point_of(s)) > t * t)
        });
        seps.sort_by(|a, b| b.score.total_cmp(&a.score));
        seps
    }

    /// Adds `seps` to the frame on screen as point plants, one undo step each.
    fn accept_seps(&mut self, seps: &[ScoredSep]) {
        let Some(key) = self.current_key() else {
            return;
        };
        let Some(class) = self.accepted_class() else {
            self.message(
                Level::Error,
                "The dataset declares no point class to accept predictions as".into(),
            );
            return;
        };
        let mut added = 0usize;
        for sep in seps {
            let edit = Edit::AddPoint {
                class: class.clone(),
                sep: point_of(sep),
            };
            if !self.apply_review_edit(&key, &edit) {
                break;
            }
            added += 1;
        }
        if added > 0 {
            let s = if added == 1 { "" } else { "s" };
            self.message(
                Level::Info,
                format!("Accepted {added} prediction{s} as {class} on {key} (Ctrl+Z undoes)"),
            );
        }
    }

    fn apply_review_edit(&mut self, key: &FrameKey, edit: &Edit) -> bool {
        let Some(doc) = &mut self.doc else {
            return false;
        };
        match doc.apply(key, edit) {
            Ok(_) => true,
            Err(e) => {
                self.canvas_error(format!("Not accepted: {e}"));
                false
            }
        }
    }

    /// "Accept prediction": the false positive the walk or the gallery is at, else the
    /// unexplained prediction nearest the pointer (within 15 px on screen), else the best one of
    /// the frame; only predictions no annotated SEP within the distance explains.
    pub(in crate::gui) fn accept_prediction(&mut self) {
        let candidates = self.unexplained_predictions();
        let walked = self
            .review
            .walk
            .and_then(|i| self.review_errors().get(i).copied())
            .filter(|e| e.frame == self.current.1 && e.score.is_some())
            .and_then(|e| {
                candidates
                    .iter()
                    .find(|s| point_of(s).distance_squared(e.at) < 1e-12)
                    .copied()
            });
        if let Some(sep) = walked {
            self.accept_seps(&[sep]);
            return;
        }
        let near_pointer = self.pointer_in_image.and_then(|p| {
            let reach = self.transform.map_or(15.0, |t| t.image_len(15.0));
            candidates
                .iter()
                .filter(|s| point_of(s).distance_squared(p) <= reach * reach)
                .min_by(|a, b| {
                    point_of(a)
                        .distance_squared(p)
                        .total_cmp(&point_of(b).distance_squared(p))
                })
                .copied()
        });
        match near_pointer.or_else(|| candidates.first().copied()) {
            Some(sep) => self.accept_seps(&[sep]),
            None => self.canvas_error(
                "No prediction above the cut-off is left without an annotated SEP nearby".into(),
            ),
        }
    }

    /// "Accept predictions on frame": every unexplained prediction above the cut-off.
    pub(in crate::gui) fn accept_predictions_on_frame(&mut self) {
        let candidates = self.unexplained_predictions();
        if candidates.is_empty() {
            self.canvas_error(
                "No prediction above the cut-off is left without an annotated SEP nearby".into(),
            );
            return;
        }
        self.accept_seps(&candidates);
    }

    /// "Predictions as proposals": the unexplained predictions become proposals, accepted one by
    /// one or all, as with Copy from previous frame.
    pub(in crate::gui) fn predictions_as_proposals(&mut self) {
        let Some(key) = self.current_key() else {
            return;
        };
        let Some(class) = self.accepted_class() else {
            return;
        };
        let plants: Vec<crate::dataset::Plant> = self
            .unexplained_predictions()
            .iter()
            .enumerate()
            .map(|(i, s)| crate::dataset::Plant::point(i as u64 + 1, &class, point_of(s)))
            .collect();
        if plants.is_empty() {
            self.canvas_error("No prediction above the cut-off to propose".into());
            return;
        }
        let n = plants.len();
        self.proposals = Some(Proposals {
            key,
            plants,
            shift: crate::registration::Shift::default(),
        });
        self.message(
            Level::Info,
            format!("{n} predictions proposed (Shift+A accepts all; click one to accept it)"),
        );
    }

    /// Goes to the next (or previous) error of the sequence, zoomed on it.
    pub(in crate::gui) fn walk_errors(&mut self, forward: bool) {
        let errors = self.review_errors();
        if errors.is_empty() {
            self.canvas_error("No errors at this threshold and cut-off".into());
            return;
        }
        let n = errors.len();
        let next = match self.review.walk {
            None => {
                if forward {
                    0
                } else {
                    n - 1
                }
            }
            Some(i) if forward => (i + 1) % n,
            Some(i) => (i + n - 1) % n,
        };
        self.go_to_error(next);
    }

    /// Shows error `index` of [`Self::review_errors`], zoomed on it.
    pub(in crate::gui) fn go_to_error(&mut self, index: usize) {
        let Some(error) = self.review_errors().get(index).copied() else {
            return;
        };
        self.review.walk = Some(index);
        let seq = self.current.0;
        if self.current.1 != error.frame {
            self.go_to(seq, error.frame);
        }
        self.view
            .zoom_on(egui::pos2(error.at.x as f32, error.at.y as f32), 2.0);
    }
}
