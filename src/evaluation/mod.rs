//! Matching detected SEPs to annotated ones: per-detection outcomes, PR curves, AP and MAD (DESIGN §4.4).
//!
//! # The rule
//!
//! For a set of frames (a sequence, or any selection):
//! 1. All detections of all frames are pooled and sorted by score, highest first. Ties keep frame
//!    order, then the order of the detections within their frame.
//! 2. Each detection goes to the *nearest annotated SEP of its frame*, certain or uncertain, and
//!    to that one only. Distances are Euclidean, in full-resolution pixels. When two annotated
//!    SEPs are exactly as near, a certain one wins over an uncertain one, then the lower index.
//! 3. If that nearest SEP is uncertain and within the threshold t (distance ≤ t), the detection
//!    is **ignored**: neither a true nor a false positive, and no point on the PR curve.
//! 4. Otherwise it is a **true positive** when the nearest SEP is certain, its distance is ≤ t
//!    (inclusive) and no higher-ranked detection has taken that SEP; it then takes it. Anything
//!    else is a **false positive**: a frame without annotations, a nearest SEP beyond t, an
//!    uncertain nearest SEP beyond t, or a nearest SEP already taken, *even when another free
//!    certain SEP lies within t* (the detection belongs to its nearest SEP only).
//! 5. After each detection that is not ignored, precision = TP / (TP + FP) and recall =
//!    TP / n_gt, where n_gt counts the certain SEPs only (uncertain ones are never missed).
//! 6. AP is the all-point interpolated area under the precision envelope (PASCAL VOC 2010 and
//!    later): the precision at recall r is the highest precision reached at any recall ≥ r, and
//!    recall beyond the last point contributes nothing. MAD (mean accepted distance) is the mean
//!    distance of the true positives to their SEPs.
//!
//! Empty input: no detections give AP 0, no curve and no MAD; no certain SEP (n_gt = 0) gives
//! recall 0 at every point and AP 0, since there is nothing to find.
//!
//! Outcomes do not depend on which other frames are pooled with a frame (a detection competes
//! only with the detections of its own frame for a SEP), so a sequence's outcomes are the same
//! when it is evaluated alone or with other sequences; only the curve and AP change.

mod compare;
mod distance;
mod review;

pub use compare::{Disagreement, FrameErrors, disagreement, frame_errors};
pub(crate) use distance::valid_gsd;
pub use distance::{Distance, DistanceError, default_curve_thresholds, default_table_threshold};
pub use review::{FrameCounts, Review, Slid};

use std::cmp::Ordering;

use serde::{Deserialize, Serialize};

use crate::dataset::model::{FrameAnnotation, ScoredSep};
use crate::geometry::Point;

/// One frame to evaluate: its annotated SEPs and its detections, all in full-resolution pixels.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameInput {
    /// Certain SEPs: these are found or missed, and count in n_gt.
    pub gt: Vec<Point>,
    /// Uncertain SEPs: a detection nearest to one of these and within the threshold is ignored.
    pub uncertain: Vec<Point>,
    pub detections: Vec<ScoredSep>,
}

impl FrameInput {
    /// Checks that every coordinate and score is a finite number.
    pub fn validate(&self) -> Result<(), FrameInputError> {
        if let Some(i) = self.gt.iter().position(|p| !p.is_finite()) {
            return Err(FrameInputError::NonFiniteSep(i));
        }
        if let Some(i) = self.uncertain.iter().position(|p| !p.is_finite()) {
            return Err(FrameInputError::NonFiniteUncertainSep(i));
        }
        let finite = |d: &ScoredSep| d.x.is_finite() && d.y.is_finite() && d.score.is_finite();
        if let Some(i) = self.detections.iter().position(|d| !finite(d)) {
            return Err(FrameInputError::NonFiniteDetection(i));
        }
        Ok(())
    }

    /// A frame's certain and uncertain SEPs from its annotation, with its detections.
    pub fn from_annotation(annotation: &FrameAnnotation, detections: Vec<ScoredSep>) -> Self {
        Self {
            gt: annotation.certain_seps(),
            uncertain: annotation.uncertain_seps(),
            detections,
        }
    }
}

/// What one detection counted as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    TruePositive,
    FalsePositive,
    Ignored,
}

/// One detection's outcome, in rank order (score descending) within [`Evaluation::outcomes`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionOutcome {
    /// Index of the frame in the input.
    pub frame: usize,
    /// Index of the detection within its frame.
    pub detection: usize,
    pub kind: Outcome,
    /// Index into the frame's `gt` of the nearest annotated SEP, when that one is certain.
    pub nearest_gt: Option<usize>,
    /// Index into the frame's `uncertain` of the nearest annotated SEP, when that one is
    /// uncertain. At most one of `nearest_gt` and `nearest_uncertain` is set; neither when the
    /// frame has no annotated SEP.
    pub nearest_uncertain: Option<usize>,
    /// Distance to the nearest annotated SEP in full-resolution px (None without one).
    pub distance_px: Option<f64>,
}

/// One point of a precision-recall curve: the state after a detection that was not ignored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PrPoint {
    /// The score of the detection this point follows.
    pub score: f64,
    pub precision: f64,
    pub recall: f64,
}

/// The result of evaluating a set of frames at one threshold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub threshold_px: f64,
    /// Number of certain SEPs.
    pub n_gt: usize,
    /// Number of detections, ignored ones included.
    pub n_detections: usize,
    pub tp: usize,
    pub fp: usize,
    /// Certain SEPs that no detection took: n_gt − tp.
    pub fn_count: usize,
    pub ignored: usize,
    pub ap: f64,
    /// Mean distance of the true positives, px; None without any.
    pub mad_px: Option<f64>,
    /// One point after each detection that was not ignored, in rank order.
    pub curve: Vec<PrPoint>,
    /// Every detection, in rank order.
    pub outcomes: Vec<DetectionOutcome>,
    /// Certain SEPs no detection took, as (frame, index into `gt`), in frame then index order.
    pub missed: Vec<(usize, usize)>,
}

/// A frame the evaluation refuses rather than turn into garbage numbers.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FrameInputError {
    #[error("annotated SEP {0} has a coordinate that is not a finite number")]
    NonFiniteSep(usize),
    #[error("uncertain SEP {0} has a coordinate that is not a finite number")]
    NonFiniteUncertainSep(usize),
    #[error("detection {0} has a coordinate or score that is not a finite number")]
    NonFiniteDetection(usize),
}

/// Input the evaluation refuses.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EvaluationError {
    #[error("the distance threshold must be a finite number of px ≥ 0, got {0}")]
    BadThreshold(f64),
    #[error("frame {frame}: {problem}")]
    BadFrame {
        frame: usize,
        problem: FrameInputError,
    },
}

/// Evaluates `frames` at one threshold (full-resolution px, inclusive) by the rule in the
/// [module docs](self).
pub fn evaluate(frames: &[FrameInput], threshold_px: f64) -> Result<Evaluation, EvaluationError> {
    check_threshold(threshold_px)?;
    validate(frames)?;
    Ok(score(frames, &rank(frames), threshold_px))
}

/// Evaluates `frames` at several thresholds, in the order given. The ranking and the nearest
/// annotated SEP of every detection are computed once and shared by all thresholds.
pub fn evaluate_thresholds(
    frames: &[FrameInput],
    thresholds_px: &[f64],
) -> Result<Vec<Evaluation>, EvaluationError> {
    for &t in thresholds_px {
        check_threshold(t)?;
    }
    validate(frames)?;
    let ranked = rank(frames);
    Ok(thresholds_px
        .iter()
        .map(|&t| score(frames, &ranked, t))
        .collect())
}

fn check_threshold(threshold_px: f64) -> Result<(), EvaluationError> {
    if threshold_px.is_finite() && threshold_px >= 0.0 {
        Ok(())
    } else {
        Err(EvaluationError::BadThreshold(threshold_px))
    }
}

fn validate(frames: &[FrameInput]) -> Result<(), EvaluationError> {
    for (frame, input) in frames.iter().enumerate() {
        input
            .validate()
            .map_err(|problem| EvaluationError::BadFrame { frame, problem })?;
    }
    Ok(())
}

/// The nearest annotated SEP of a detection, with its distance in px.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Nearest {
    Nothing,
    Certain(usize, f64),
    Uncertain(usize, f64),
}

/// A detection in rank order, with its nearest annotated SEP.
#[derive(Clone, Copy, Debug)]
struct Ranked {
    frame: usize,
    detection: usize,
    score: f64,
    nearest: Nearest,
}

/// Pools, sorts and finds the nearest annotated SEP of every detection (input already validated).
fn rank(frames: &[FrameInput]) -> Vec<Ranked> {
    let mut ranked: Vec<Ranked> = frames
        .iter()
        .enumerate()
        .flat_map(|(frame, input)| {
            input
                .detections
                .iter()
                .enumerate()
                .map(move |(detection, det)| Ranked {
                    frame,
                    detection,
                    score: det.score,
                    nearest: nearest_annotation(input, det.point()),
                })
        })
        .collect();
    // Stable sort on the score alone keeps frame order, then detection order, for ties. Scores
    // are finite here, so `partial_cmp` never fails (and treats 0.0 and -0.0 as a tie).
    ranked.sort_by(|a, b| b.score.partial_cmp(&a.score).unwrap_or(Ordering::Equal));
    ranked
}

/// The nearest annotated SEP of `frame` to `p`: certain ones win ties, then lower indices.
///
/// A linear scan, written by hand: a frame holds tens to a few hundred SEPs, where a scan over a
/// contiguous array beats building a spatial index for each frame.
fn nearest_annotation(frame: &FrameInput, p: Point) -> Nearest {
    let mut best = Nearest::Nothing;
    let mut best_d2 = f64::INFINITY;
    for (i, sep) in frame.gt.iter().enumerate() {
        let d2 = p.distance_squared(*sep);
        if d2 < best_d2 {
            best_d2 = d2;
            best = Nearest::Certain(i, 0.0);
        }
    }
    for (i, sep) in frame.uncertain.iter().enumerate() {
        let d2 = p.distance_squared(*sep);
        if d2 < best_d2 {
            best_d2 = d2;
            best = Nearest::Uncertain(i, 0.0);
        }
    }
    let d = best_d2.sqrt();
    match best {
        Nearest::Nothing => Nearest::Nothing,
        Nearest::Certain(i, _) => Nearest::Certain(i, d),
        Nearest::Uncertain(i, _) => Nearest::Uncertain(i, d),
    }
}

/// Applies the matching rule at threshold `t` to detections already ranked.
fn score(frames: &[FrameInput], ranked: &[Ranked], t: f64) -> Evaluation {
    let n_gt: usize = frames.iter().map(|f| f.gt.len()).sum();
    let mut taken: Vec<Vec<bool>> = frames.iter().map(|f| vec![false; f.gt.len()]).collect();
    let mut outcomes = Vec::with_capacity(ranked.len());
    let mut curve = Vec::with_capacity(ranked.len());
    let (mut tp, mut fp, mut ignored) = (0usize, 0usize, 0usize);
    let mut tp_distance_sum = 0.0;
    for r in ranked {
        let (kind, nearest_gt, nearest_uncertain, distance_px) = match r.nearest {
            Nearest::Nothing => (Outcome::FalsePositive, None, None, None),
            Nearest::Uncertain(i, d) => {
                let kind = if d <= t {
                    Outcome::Ignored
                } else {
                    Outcome::FalsePositive
                };
                (kind, None, Some(i), Some(d))
            }
            Nearest::Certain(i, d) => {
                // Indices come from `rank`, over these same frames.
                let slot = &mut taken[r.frame][i];
                let kind = if d <= t && !*slot {
                    *slot = true;
                    tp_distance_sum += d;
                    Outcome::TruePositive
                } else {
                    Outcome::FalsePositive
                };
                (kind, Some(i), None, Some(d))
            }
        };
        match kind {
            Outcome::TruePositive => tp += 1,
            Outcome::FalsePositive => fp += 1,
            Outcome::Ignored => ignored += 1,
        }
        if kind != Outcome::Ignored {
            curve.push(PrPoint {
                score: r.score,
                precision: tp as f64 / (tp + fp) as f64,
                recall: if n_gt == 0 {
                    0.0
                } else {
                    tp as f64 / n_gt as f64
                },
            });
        }
        outcomes.push(DetectionOutcome {
            frame: r.frame,
            detection: r.detection,
            kind,
            nearest_gt,
            nearest_uncertain,
            distance_px,
        });
    }
    let missed = taken
        .iter()
        .enumerate()
        .flat_map(|(frame, slots)| {
            slots
                .iter()
                .enumerate()
                .filter(|(_, taken)| !**taken)
                .map(move |(index, _)| (frame, index))
        })
        .collect();
    Evaluation {
        threshold_px: t,
        n_gt,
        n_detections: ranked.len(),
        tp,
        fp,
        fn_count: n_gt - tp,
        ignored,
        ap: average_precision(&curve),
        mad_px: (tp > 0).then(|| tp_distance_sum / tp as f64),
        curve,
        outcomes,
        missed,
    }
}

/// A score cut-off and what the evaluation counts there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OperatingPoint {
    /// Detections scored at or above this are kept.
    pub score: f64,
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
}

/// The cut-off of a curve in rank order at which F1 = 2PR / (P + R) is highest: the model's
/// operating point, where a map or a count needs one cut-off. Only cut-offs between two
/// different scores count (a cut-off keeps every detection of its score); ties of F1 go to the
/// highest cut-off. `None` for a curve without a true positive.
pub fn best_f1(curve: &[PrPoint]) -> Option<OperatingPoint> {
    let mut best: Option<OperatingPoint> = None;
    for (k, p) in curve.iter().enumerate() {
        if curve.get(k + 1).is_some_and(|next| next.score == p.score) {
            continue;
        }
        if p.precision + p.recall <= 0.0 {
            continue;
        }
        let f1 = 2.0 * p.precision * p.recall / (p.precision + p.recall);
        if best.is_none_or(|b| f1 > b.f1) {
            best = Some(OperatingPoint {
                score: p.score,
                precision: p.precision,
                recall: p.recall,
                f1,
            });
        }
    }
    best
}

/// All-point interpolated AP (PASCAL VOC 2010 and later) of a curve in rank order: the sum over
/// the curve's points of the recall gained at that point times the precision envelope there
/// (the highest precision at that point or any later one). An empty curve gives 0.
pub fn average_precision(curve: &[PrPoint]) -> f64 {
    let mut envelope: Vec<f64> = curve.iter().map(|p| p.precision).collect();
    for k in (1..envelope.len()).rev() {
        envelope[k - 1] = envelope[k - 1].max(envelope[k]);
    }
    let mut ap = 0.0;
    let mut previous_recall = 0.0;
    for (point, precision) in curve.iter().zip(envelope) {
        ap += (point.recall - previous_recall) * precision;
        previous_recall = point.recall;
    }
    ap
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.
mod tests {
    use super::*;

    fn det(x: f64, y: f64, score: f64) -> ScoredSep {
        ScoredSep { x, y, score }
    }

    fn frame(gt: &[[f64; 2]], uncertain: &[[f64; 2]], dets: &[[f64; 3]]) -> FrameInput {
        FrameInput {
            gt: gt.iter().copied().map(Point::from).collect(),
            uncertain: uncertain.iter().copied().map(Point::from).collect(),
            detections: dets.iter().map(|d| det(d[0], d[1], d[2])).collect(),
        }
    }

    #[test]
    fn the_best_f1_cut_off_lies_between_two_scores() {
        let p = |score, precision, recall| PrPoint {
            score,
            precision,
            recall,
        };
        // 4 SEPs: hits at 0.9 and 0.8, a miss at 0.7, a hit and a miss both at 0.6, a hit at
        // 0.5. F1 after each distinct score: 0.667, 0.571, 0.667 (0.6: P 3/5, R 3/4), 0.8.
        let curve = [
            p(0.9, 1.0, 0.25),
            p(0.8, 1.0, 0.5),
            p(0.7, 2.0 / 3.0, 0.5),
            p(0.6, 0.75, 0.75),
            p(0.6, 0.6, 0.75),
            p(0.5, 4.0 / 6.0, 1.0),
        ];
        let best = best_f1(&curve).unwrap();
        assert_eq!(best.score, 0.5);
        assert!((best.f1 - 0.8).abs() < 1e-12);
        // Without the last hit: 0.8 (F1 0.667) beats 0.6 (0.667 too: the higher cut-off wins).
        let best = best_f1(&curve[..5]).unwrap();
        assert_eq!(best.score, 0.8);
        assert!(best_f1(&[]).is_none());
        assert!(best_f1(&[p(0.4, 0.0, 0.0)]).is_none());
    }

    #[test]
    fn nearest_taken_means_false_positive_even_with_a_free_sep_in_range() {
        // The second detection's nearest SEP (0, 0) is taken; (8, 0) is free and within 10 px,
        // but a detection goes to its nearest SEP only.
        let f = frame(
            &[[0.0, 0.0], [8.0, 0.0]],
            &[],
            &[[0.0, 0.0, 0.9], [3.0, 0.0, 0.8]],
        );
        let e = evaluate(&[f], 10.0).expect("valid");
        assert_eq!((e.tp, e.fp, e.fn_count), (1, 1, 1));
        assert_eq!(e.missed, vec![(0, 1)]);
        assert_eq!(e.outcomes[1].nearest_gt, Some(0));
        assert_eq!(e.outcomes[1].kind, Outcome::FalsePositive);
    }

    #[test]
    fn ties_prefer_certain_then_lower_index() {
        let f = frame(
            &[[0.0, 0.0], [4.0, 0.0]],
            &[[2.0, 2.0]],
            &[[2.0, 0.0, 0.5], [2.0, 1.0, 0.4]],
        );
        let e = evaluate(&[f], 5.0).expect("valid");
        // (2, 0) is 2 px from both certain SEPs and from the uncertain one: the first certain.
        assert_eq!(e.outcomes[0].nearest_gt, Some(0));
        assert_eq!(e.outcomes[0].kind, Outcome::TruePositive);
        // (2, 1) is nearest to the uncertain SEP (1 px): ignored.
        assert_eq!(e.outcomes[1].nearest_uncertain, Some(0));
        assert_eq!(e.outcomes[1].kind, Outcome::Ignored);
        assert_eq!(e.curve.len(), 1);
    }

    #[test]
    fn score_ties_keep_frame_then_detection_order() {
        let a = frame(&[[0.0, 0.0]], &[], &[[50.0, 0.0, 0.5], [0.0, 0.0, 0.5]]);
        let b = frame(&[[0.0, 0.0]], &[], &[[0.0, 0.0, 0.5]]);
        let e = evaluate(&[a, b], 10.0).expect("valid");
        let order: Vec<(usize, usize)> =
            e.outcomes.iter().map(|o| (o.frame, o.detection)).collect();
        assert_eq!(order, vec![(0, 0), (0, 1), (1, 0)]);
        let precision: Vec<f64> = e.curve.iter().map(|p| p.precision).collect();
        assert_eq!(precision, vec![0.0, 0.5, 2.0 / 3.0]);
    }

    #[test]
    fn empty_inputs() {
        let e = evaluate(&[], 10.0).expect("valid");
        assert_eq!((e.n_gt, e.tp, e.fp, e.ap, e.mad_px), (0, 0, 0, 0.0, None));
        let only_dets = frame(&[], &[], &[[1.0, 1.0, 0.3]]);
        let e = evaluate(&[only_dets], 10.0).expect("valid");
        assert_eq!((e.fp, e.ap), (1, 0.0));
        assert_eq!(e.outcomes[0].distance_px, None);
        assert_eq!(e.curve[0].recall, 0.0);
        assert!(evaluate_thresholds(&[], &[]).expect("valid").is_empty());
    }

    #[test]
    fn refuses_non_finite_input() {
        let bad_det = frame(&[[0.0, 0.0]], &[], &[[0.0, 0.0, f64::NAN]]);
        assert_eq!(
            evaluate(&[FrameInput::default(), bad_det], 10.0),
            Err(EvaluationError::BadFrame {
                frame: 1,
                problem: FrameInputError::NonFiniteDetection(0)
            })
        );
        let bad_gt = frame(&[[0.0, 0.0], [f64::INFINITY, 0.0]], &[], &[]);
        assert_eq!(bad_gt.validate(), Err(FrameInputError::NonFiniteSep(1)));
        let bad_uncertain = frame(&[], &[[0.0, f64::NAN]], &[]);
        assert_eq!(
            bad_uncertain.validate(),
            Err(FrameInputError::NonFiniteUncertainSep(0))
        );
        let message = evaluate(&[bad_gt], 10.0).expect_err("bad").to_string();
        assert_eq!(
            message,
            "frame 0: annotated SEP 1 has a coordinate that is not a finite number"
        );
        for t in [f64::NAN, -1.0, f64::INFINITY] {
            assert!(matches!(
                evaluate(&[], t),
                Err(EvaluationError::BadThreshold(_))
            ));
        }
    }

    #[test]
    fn thresholds_share_one_ranking() {
        let f = frame(
            &[[0.0, 0.0], [100.0, 0.0]],
            &[[50.0, 0.0]],
            &[[5.0, 0.0, 0.9], [112.0, 0.0, 0.8], [45.0, 0.0, 0.7]],
        );
        let all = evaluate_thresholds(std::slice::from_ref(&f), &[4.0, 6.0, 20.0]).expect("valid");
        for (e, t) in all.iter().zip([4.0, 6.0, 20.0]) {
            assert_eq!(e, &evaluate(std::slice::from_ref(&f), t).expect("valid"));
        }
        assert_eq!((all[0].tp, all[0].fp, all[0].ignored), (0, 3, 0));
        assert_eq!((all[1].tp, all[1].fp, all[1].ignored), (1, 1, 1));
        assert_eq!((all[2].tp, all[2].fp, all[2].ignored), (2, 0, 1));
        assert_eq!(all[2].mad_px, Some(8.5));
    }

    #[test]
    fn from_annotation_splits_certain_and_uncertain() {
        use crate::dataset::model::{ImageSize, Plant};
        let mut annotation = FrameAnnotation::new(ImageSize {
            width: 10,
            height: 10,
        });
        annotation
            .plants
            .push(Plant::point(1, "sugar_beet", Point::new(1.0, 2.0)));
        let mut unsure = Plant::point(2, "dicot_weed", Point::new(3.0, 4.0));
        unsure.uncertain = true;
        annotation.plants.push(unsure);
        let f = FrameInput::from_annotation(&annotation, vec![det(1.0, 2.0, 1.0)]);
        assert_eq!(f.gt, vec![Point::new(1.0, 2.0)]);
        assert_eq!(f.uncertain, vec![Point::new(3.0, 4.0)]);
    }

    #[test]
    fn ap_uses_the_precision_envelope() {
        let curve =
            [(0.0, 0.0), (0.5, 0.5), (1.0 / 3.0, 0.5), (0.5, 1.0)].map(|(precision, recall)| {
                PrPoint {
                    score: 0.0,
                    precision,
                    recall,
                }
            });
        // Recall 0 → 0.5 at envelope 0.5, 0.5 → 1 at envelope 0.5.
        assert!((average_precision(&curve) - 0.5).abs() < 1e-12);
        assert_eq!(average_precision(&[]), 0.0);
    }
}

#[cfg(test)]
mod proptests;
