//! A model's errors frame by frame, for review: the outcomes of [`evaluate`](super::evaluate) at
//! any distance threshold and any score cut-off, recomputed cheaply while a slider moves.
//!
//! The nearest annotated SEP of a detection and the rank order depend on neither the threshold
//! nor the cut-off, so [`Review::new`] finds them once. A cut-off keeps the detections scored at
//! or above it; in rank order these are a prefix of the ranking, and since a detection competes
//! only with higher-ranked ones, their outcomes are exactly those of evaluating the kept
//! detections alone. [`Review::at`] is therefore one pass over that prefix.

use serde::{Deserialize, Serialize};

use super::{
    Evaluation, EvaluationError, FrameInput, Outcome, Ranked, check_threshold, rank, score,
    validate,
};

/// The frames of a review with their detections ranked once.
#[derive(Clone, Debug)]
pub struct Review {
    frames: Vec<FrameInput>,
    ranked: Vec<Ranked>,
}

/// What a move of review mode's sliders recomputes ([`Review::slide`]).
#[derive(Clone, Debug)]
pub struct Slid {
    /// At the chosen threshold and cut-off.
    pub evaluation: Evaluation,
    /// Per frame of the review, in frame order.
    pub counts: Vec<FrameCounts>,
    /// The whole curve (no cut-off) at each curve threshold, in the order given.
    pub curves: Vec<Evaluation>,
}

/// What one frame counts at a threshold and cut-off.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameCounts {
    pub tp: usize,
    pub fp: usize,
    /// Certain SEPs no kept detection took.
    pub fn_count: usize,
    pub ignored: usize,
}

impl FrameCounts {
    /// False positives and false negatives together.
    pub fn errors(&self) -> usize {
        self.fp + self.fn_count
    }
}

impl Review {
    /// Ranks the detections of `frames`; refuses non-finite coordinates or scores.
    pub fn new(frames: Vec<FrameInput>) -> Result<Self, EvaluationError> {
        validate(&frames)?;
        let ranked = rank(&frames);
        Ok(Self { frames, ranked })
    }

    pub fn frames(&self) -> &[FrameInput] {
        &self.frames
    }

    /// Number of detections (before any cut-off).
    pub fn n_detections(&self) -> usize {
        self.ranked.len()
    }

    /// The evaluation of the detections scored `min_score` or higher at `threshold_px`: the
    /// outcomes, counts and missed SEPs at that cut-off; its curve and AP cover the kept
    /// detections only (for the whole curve, give a cut-off of −∞).
    pub fn at(&self, threshold_px: f64, min_score: f64) -> Result<Evaluation, EvaluationError> {
        check_threshold(threshold_px)?;
        // Ranked by score, highest first: the kept detections are a prefix. A NaN cut-off keeps
        // nothing (no score compares as ≥ NaN).
        let kept = self.ranked.partition_point(|r| r.score >= min_score);
        let kept = self.ranked.get(..kept).unwrap_or_default();
        Ok(score(&self.frames, kept, threshold_px))
    }

    /// Everything review mode shows after a slider moved: the outcomes and per-frame counts at
    /// (`threshold_px`, `min_score`) and the whole PR curve at each of `curve_thresholds_px`.
    pub fn slide(
        &self,
        threshold_px: f64,
        min_score: f64,
        curve_thresholds_px: &[f64],
    ) -> Result<Slid, EvaluationError> {
        let evaluation = self.at(threshold_px, min_score)?;
        let counts = self.frame_counts(&evaluation);
        let curves = curve_thresholds_px
            .iter()
            .map(|&t| self.at(t, f64::NEG_INFINITY))
            .collect::<Result<_, _>>()?;
        Ok(Slid {
            evaluation,
            counts,
            curves,
        })
    }

    /// The counts of every frame in an evaluation of this review, in frame order.
    pub fn frame_counts(&self, evaluation: &Evaluation) -> Vec<FrameCounts> {
        let mut counts = vec![FrameCounts::default(); self.frames.len()];
        for o in &evaluation.outcomes {
            if let Some(c) = counts.get_mut(o.frame) {
                match o.kind {
                    Outcome::TruePositive => c.tp += 1,
                    Outcome::FalsePositive => c.fp += 1,
                    Outcome::Ignored => c.ignored += 1,
                }
            }
        }
        for &(frame, _) in &evaluation.missed {
            if let Some(c) = counts.get_mut(frame) {
                c.fn_count += 1;
            }
        }
        counts
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.
mod tests {
    use super::super::evaluate;
    use super::*;
    use crate::dataset::model::ScoredSep;
    use crate::geometry::Point;

    fn frame(gt: &[[f64; 2]], uncertain: &[[f64; 2]], dets: &[[f64; 3]]) -> FrameInput {
        FrameInput {
            gt: gt.iter().copied().map(Point::from).collect(),
            uncertain: uncertain.iter().copied().map(Point::from).collect(),
            detections: dets
                .iter()
                .map(|d| ScoredSep {
                    x: d[0],
                    y: d[1],
                    score: d[2],
                })
                .collect(),
        }
    }

    fn frames() -> Vec<FrameInput> {
        vec![
            frame(
                &[[0.0, 0.0], [100.0, 0.0]],
                &[[50.0, 50.0]],
                &[
                    [3.0, 0.0, 0.9],
                    [1.0, 0.0, 0.4],
                    [52.0, 50.0, 0.3],
                    [300.0, 0.0, 0.2],
                ],
            ),
            frame(
                &[[10.0, 10.0]],
                &[],
                &[[11.0, 10.0, 0.6], [400.0, 9.0, 0.5]],
            ),
            frame(&[], &[], &[]),
        ]
    }

    #[test]
    fn a_cut_off_is_the_evaluation_of_the_kept_detections() {
        let review = Review::new(frames()).expect("valid");
        for min_score in [f64::NEG_INFINITY, 0.0, 0.25, 0.45, 0.6, 0.95] {
            for t in [0.5, 2.5, 5.0, 500.0] {
                let kept: Vec<FrameInput> = frames()
                    .into_iter()
                    .map(|mut f| {
                        f.detections.retain(|d| d.score >= min_score);
                        f
                    })
                    .collect();
                let expected = evaluate(&kept, t).expect("valid");
                let got = review.at(t, min_score).expect("valid");
                assert_eq!(
                    (
                        got.tp,
                        got.fp,
                        got.fn_count,
                        got.ignored,
                        got.ap,
                        got.mad_px
                    ),
                    (
                        expected.tp,
                        expected.fp,
                        expected.fn_count,
                        expected.ignored,
                        expected.ap,
                        expected.mad_px
                    ),
                    "t {t}, cut-off {min_score}"
                );
                assert_eq!(got.missed, expected.missed);
            }
        }
    }

    #[test]
    fn frame_counts_add_up_to_the_totals() {
        let review = Review::new(frames()).expect("valid");
        let e = review.at(5.0, 0.35).expect("valid");
        let counts = review.frame_counts(&e);
        assert_eq!(
            counts,
            vec![
                FrameCounts {
                    tp: 1,
                    fp: 1,
                    fn_count: 1,
                    ignored: 0
                },
                FrameCounts {
                    tp: 1,
                    fp: 1,
                    fn_count: 0,
                    ignored: 0
                },
                FrameCounts::default(),
            ]
        );
        assert_eq!(counts.iter().map(|c| c.tp).sum::<usize>(), e.tp);
        assert_eq!(
            counts.iter().map(FrameCounts::errors).sum::<usize>(),
            e.fp + e.fn_count
        );
        // Below the uncertain detection's score it is ignored.
        let e = review.at(5.0, 0.3).expect("valid");
        assert_eq!(review.frame_counts(&e)[0].ignored, 1);
    }

    #[test]
    fn refuses_bad_input() {
        let mut bad = frames();
        bad[1].detections[0].x = f64::NAN;
        assert!(matches!(
            Review::new(bad),
            Err(EvaluationError::BadFrame { frame: 1, .. })
        ));
        let review = Review::new(frames()).expect("valid");
        assert!(review.at(f64::NAN, 0.0).is_err());
        assert_eq!(review.at(5.0, f64::NAN).expect("valid").n_detections, 0);
    }
}
