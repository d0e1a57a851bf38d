//! Two predictions sets of the same frames side by side: which errors each makes that the other
//! does not (review mode's comparison of two models, or of a model and an older run of it).
//!
//! Both sets are evaluated against the same annotations, so a missed SEP is the same annotated
//! SEP under both (the same index into the frame's certain SEPs): either both miss it, or one
//! does alone. False positives are predictions, and the two sets predict different points: a
//! false positive of A is A's alone when B has no false positive within the distance threshold
//! of it (otherwise both made that mistake), and the same the other way round.

use super::{Evaluation, FrameInput, Outcome};
use crate::geometry::Point;

/// One frame's errors under one predictions set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameErrors {
    /// Indices of the frame's certain SEPs ([`FrameInput::gt`]) the set misses, ascending.
    pub missed: Vec<usize>,
    /// The set's false positives: the detection's index in the frame and where it is.
    pub false_positives: Vec<(usize, Point)>,
}

/// The errors of every frame of `evaluation`, an evaluation of `frames`, in frame order.
pub fn frame_errors(evaluation: &Evaluation, frames: &[FrameInput]) -> Vec<FrameErrors> {
    let mut errors = vec![FrameErrors::default(); frames.len()];
    for o in &evaluation.outcomes {
        if o.kind != Outcome::FalsePositive {
            continue;
        }
        let det = frames
            .get(o.frame)
            .and_then(|f| f.detections.get(o.detection));
        if let (Some(e), Some(det)) = (errors.get_mut(o.frame), det) {
            e.false_positives.push((o.detection, det.point()));
        }
    }
    for &(frame, gt) in &evaluation.missed {
        if let Some(e) = errors.get_mut(frame) {
            e.missed.push(gt);
        }
    }
    for e in &mut errors {
        e.missed.sort_unstable();
    }
    errors
}

/// What the errors of one frame under A and under B do not share.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Disagreement {
    /// Certain SEPs (indices into the frame's `gt`) A misses and B finds.
    pub missed_only_by_a: Vec<usize>,
    /// Certain SEPs B misses and A finds.
    pub missed_only_by_b: Vec<usize>,
    /// A's false positives (detection indices in A's frame) with no false positive of B within
    /// the threshold.
    pub false_only_in_a: Vec<usize>,
    /// B's false positives with no false positive of A within the threshold.
    pub false_only_in_b: Vec<usize>,
}

impl Disagreement {
    /// Errors one set makes and the other does not, both ways.
    pub fn count(&self) -> usize {
        self.missed_only_by_a.len()
            + self.missed_only_by_b.len()
            + self.false_only_in_a.len()
            + self.false_only_in_b.len()
    }

    /// The errors A makes alone (false negatives, false positives).
    pub fn only_a(&self) -> (usize, usize) {
        (self.missed_only_by_a.len(), self.false_only_in_a.len())
    }

    /// The errors B makes alone (false negatives, false positives).
    pub fn only_b(&self) -> (usize, usize) {
        (self.missed_only_by_b.len(), self.false_only_in_b.len())
    }
}

/// The errors of one frame that A makes and B does not, and those B makes and A does not, at a
/// distance threshold in full-resolution pixels (the review's, inclusive).
pub fn disagreement(a: &FrameErrors, b: &FrameErrors, threshold_px: f64) -> Disagreement {
    Disagreement {
        missed_only_by_a: sorted_difference(&a.missed, &b.missed),
        missed_only_by_b: sorted_difference(&b.missed, &a.missed),
        false_only_in_a: unmatched(&a.false_positives, &b.false_positives, threshold_px),
        false_only_in_b: unmatched(&b.false_positives, &a.false_positives, threshold_px),
    }
}

/// The items of ascending `a` that ascending `b` lacks.
fn sorted_difference(a: &[usize], b: &[usize]) -> Vec<usize> {
    a.iter()
        .copied()
        .filter(|x| b.binary_search(x).is_err())
        .collect()
}

/// The detections of `ours` with none of `theirs` within `threshold_px`. A frame holds tens of
/// false positives, so every pair is tried.
fn unmatched(ours: &[(usize, Point)], theirs: &[(usize, Point)], threshold_px: f64) -> Vec<usize> {
    let t2 = threshold_px * threshold_px;
    ours.iter()
        .filter(|(_, p)| !theirs.iter().any(|(_, q)| p.distance_squared(*q) <= t2))
        .map(|&(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::dataset::ScoredSep;
    use crate::evaluation::evaluate;

    fn sep(x: f64, y: f64, score: f64) -> ScoredSep {
        ScoredSep { x, y, score }
    }

    fn frame(detections: Vec<ScoredSep>) -> FrameInput {
        FrameInput {
            gt: vec![
                Point::new(10.0, 10.0),
                Point::new(100.0, 10.0),
                Point::new(200.0, 200.0),
            ],
            uncertain: Vec::new(),
            detections,
        }
    }

    #[test]
    fn errors_each_set_makes_alone() {
        // A finds SEPs 0 and 1, misses 2, and is wrong at (300, 300) and (50, 150).
        let a = vec![frame(vec![
            sep(11.0, 10.0, 0.9),
            sep(101.0, 11.0, 0.8),
            sep(300.0, 300.0, 0.7),
            sep(50.0, 150.0, 0.6),
        ])];
        // B finds 0 and 2, misses 1, is wrong near A's (300, 300) and at (400, 20).
        let b = vec![frame(vec![
            sep(10.0, 12.0, 0.9),
            sep(199.0, 200.0, 0.8),
            sep(303.0, 304.0, 0.5),
            sep(400.0, 20.0, 0.4),
        ])];
        let ea = evaluate(&a, 20.0).unwrap();
        let eb = evaluate(&b, 20.0).unwrap();
        let fa = frame_errors(&ea, &a);
        let fb = frame_errors(&eb, &b);
        assert_eq!(fa[0].missed, vec![2]);
        assert_eq!(fb[0].missed, vec![1]);
        let d = disagreement(&fa[0], &fb[0], 20.0);
        assert_eq!(d.missed_only_by_a, vec![2]);
        assert_eq!(d.missed_only_by_b, vec![1]);
        // (300, 300) and (303, 304) are 5 px apart: both made that mistake.
        assert_eq!(d.false_only_in_a, vec![3]);
        assert_eq!(d.false_only_in_b, vec![3]);
        assert_eq!(d.count(), 4);
        assert_eq!((d.only_a(), d.only_b()), ((1, 1), (1, 1)));
        // At 4 px the two are apart: that mistake is each one's alone.
        let ea = evaluate(&a, 4.0).unwrap();
        let eb = evaluate(&b, 4.0).unwrap();
        let d = disagreement(&frame_errors(&ea, &a)[0], &frame_errors(&eb, &b)[0], 4.0);
        assert_eq!(d.false_only_in_a, vec![2, 3]);
        assert_eq!(d.false_only_in_b, vec![2, 3]);
    }

    #[test]
    fn a_set_against_itself_disagrees_nowhere() {
        let a = vec![frame(vec![sep(11.0, 10.0, 0.9), sep(300.0, 300.0, 0.7)])];
        let e = evaluate(&a, 20.0).unwrap();
        let f = frame_errors(&e, &a);
        assert_eq!(disagreement(&f[0], &f[0], 20.0), Disagreement::default());
    }
}
