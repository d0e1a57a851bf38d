//! Where neighbouring plants merge: annotated SEP pairs that one detection stands for.
//!
//! # The rule
//!
//! Evaluated per frame at the table threshold t (after the matching of [`crate::evaluation`]).
//! For each *missed* certain SEP m (no detection took it), take the detection d nearest to m
//! among those not ignored (ties: the lower detection index). If there is none, or d is farther
//! than 2t from m, nothing merged m: the detector simply missed it. Otherwise:
//! - **Taken by a neighbour**: d is a true positive of another certain SEP s. One likelihood
//!   peak stood for both plants and was credited to s.
//! - **Between the two**: d is a false positive lying between m and another missed certain SEP
//!   s: d is within 2t of s, inside the circle whose diameter is m–s (the angle m–d–s is at
//!   least 90°, so d is nearer to each than they are to each other), and d's nearest annotated
//!   SEP is m or s. One peak fell between two plants and matched neither.
//!   In the second case, s is the nearest such SEP to d; a pair found from both of its SEPs
//!   through the same detection is listed once.
//!
//! Uncertain SEPs never take part, and ignored detections (near an uncertain SEP) are left out.
//! The factor 2 allows a detection displaced by up to one threshold beyond the acceptance
//! radius, as one that a merged peak, pulled towards the neighbour, produces.

use serde::{Deserialize, Serialize};

use super::SequenceInput;
use crate::dataset::model::ScoredSep;
use crate::evaluation::{DetectionOutcome, Evaluation, FrameInput, Outcome};
use crate::geometry::Point;

/// How one detection merged two annotated SEPs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MergeKind {
    /// The detection is a true positive of the other SEP.
    TakenByNeighbour,
    /// The detection is a false positive between the two (both missed).
    Between,
}

/// An annotated certain SEP: its index in the frame's `gt` and its position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SepRef {
    pub index: usize,
    pub x: f64,
    pub y: f64,
}

/// The detection that stood for both SEPs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionRef {
    /// Index within the frame's detections.
    pub index: usize,
    pub x: f64,
    pub y: f64,
    pub score: f64,
    pub outcome: Outcome,
}

/// Two annotated SEPs one detection merged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MergedPair {
    pub sequence: String,
    /// The frame's name.
    pub frame: String,
    /// The frame's index within its sequence.
    pub frame_index: usize,
    pub kind: MergeKind,
    /// The missed SEP.
    pub missed: SepRef,
    /// The neighbour: the SEP the detection was credited to, or the other missed one.
    pub other: SepRef,
    /// Distance between the two SEPs.
    pub distance_px: f64,
    pub distance_mm: Option<f64>,
    pub detection: DetectionRef,
}

/// The merged pairs of one sequence, from its evaluation at the table threshold, in frame order
/// and then the missed SEP's index.
pub(crate) fn find_merged(
    sequence: &SequenceInput,
    at_table: &Evaluation,
    gsd_mm_per_px: Option<f64>,
) -> Vec<MergedPair> {
    let t = at_table.threshold_px;
    // Outcome of every detection and the missed SEPs, by frame.
    let mut outcomes: Vec<Vec<Option<DetectionOutcome>>> = sequence
        .frames
        .iter()
        .map(|f| vec![None; f.detections.len()])
        .collect();
    for o in &at_table.outcomes {
        if let Some(slot) = outcomes
            .get_mut(o.frame)
            .and_then(|f| f.get_mut(o.detection))
        {
            *slot = Some(*o);
        }
    }
    let mut missed: Vec<Vec<bool>> = sequence
        .frames
        .iter()
        .map(|f| vec![false; f.gt.len()])
        .collect();
    for &(frame, index) in &at_table.missed {
        if let Some(slot) = missed.get_mut(frame).and_then(|f| f.get_mut(index)) {
            *slot = true;
        }
    }

    let mut pairs = Vec::new();
    for (frame_index, frame) in sequence.frames.iter().enumerate() {
        let (Some(frame_outcomes), Some(frame_missed)) =
            (outcomes.get(frame_index), missed.get(frame_index))
        else {
            continue;
        };
        let mut found: Vec<(usize, usize, usize)> = Vec::new();
        for (m, &m_missed) in frame_missed.iter().enumerate() {
            if !m_missed {
                continue;
            }
            let Some(hit) = merge_of(frame, frame_outcomes, frame_missed, m, t) else {
                continue;
            };
            let key = (m.min(hit.other), m.max(hit.other), hit.detection);
            if hit.kind == MergeKind::Between && found.contains(&key) {
                continue;
            }
            found.push(key);
            let (Some(&missed_sep), Some(&other_sep), Some(det)) = (
                frame.gt.get(m),
                frame.gt.get(hit.other),
                frame.detections.get(hit.detection),
            ) else {
                continue;
            };
            let distance_px = missed_sep.distance(other_sep);
            pairs.push(MergedPair {
                sequence: sequence.id.clone(),
                frame: sequence
                    .frame_names
                    .get(frame_index)
                    .cloned()
                    .unwrap_or_default(),
                frame_index,
                kind: hit.kind,
                missed: sep_ref(m, missed_sep),
                other: sep_ref(hit.other, other_sep),
                distance_px,
                distance_mm: gsd_mm_per_px.map(|gsd| distance_px * gsd),
                detection: detection_ref(hit.detection, det, hit.outcome),
            });
        }
    }
    pairs
}

struct Hit {
    kind: MergeKind,
    other: usize,
    detection: usize,
    outcome: Outcome,
}

/// Whether missed SEP `m` of `frame` was merged with a neighbour, by the rule in the module docs.
fn merge_of(
    frame: &FrameInput,
    outcomes: &[Option<DetectionOutcome>],
    missed: &[bool],
    m: usize,
    t: f64,
) -> Option<Hit> {
    let m_point = *frame.gt.get(m)?;
    // The nearest detection that was not ignored; ties keep the lower index.
    let mut nearest: Option<(usize, f64, DetectionOutcome)> = None;
    for (j, det) in frame.detections.iter().enumerate() {
        let Some(outcome) = outcomes.get(j).copied().flatten() else {
            continue;
        };
        if outcome.kind == Outcome::Ignored {
            continue;
        }
        let d = m_point.distance(det.point());
        if nearest.is_none_or(|(_, best, _)| d < best) {
            nearest = Some((j, d, outcome));
        }
    }
    let (j, d, outcome) = nearest?;
    if d > 2.0 * t {
        return None;
    }
    let det = frame.detections.get(j)?.point();
    match outcome.kind {
        Outcome::TruePositive => {
            let other = outcome.nearest_gt.filter(|&s| s != m)?;
            Some(Hit {
                kind: MergeKind::TakenByNeighbour,
                other,
                detection: j,
                outcome: outcome.kind,
            })
        }
        Outcome::FalsePositive => {
            let between = |s: usize| -> Option<f64> {
                if s == m || !missed.get(s).copied().unwrap_or(false) {
                    return None;
                }
                let s_point = *frame.gt.get(s)?;
                let to_s = det.distance(s_point);
                let inside_thales_circle = dot(m_point, det, s_point) <= 0.0;
                (to_s <= 2.0 * t && inside_thales_circle).then_some(to_s)
            };
            let other = match outcome.nearest_gt {
                Some(k) if k == m => (0..frame.gt.len())
                    .filter_map(|s| between(s).map(|to_s| (s, to_s)))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(s, _)| s),
                Some(k) => between(k).map(|_| k),
                None => None,
            }?;
            Some(Hit {
                kind: MergeKind::Between,
                other,
                detection: j,
                outcome: outcome.kind,
            })
        }
        Outcome::Ignored => None,
    }
}

/// (a − d) · (b − d): ≤ 0 when d lies inside or on the circle with diameter a–b.
fn dot(a: Point, d: Point, b: Point) -> f64 {
    (a.x - d.x) * (b.x - d.x) + (a.y - d.y) * (b.y - d.y)
}

fn sep_ref(index: usize, p: Point) -> SepRef {
    SepRef {
        index,
        x: p.x,
        y: p.y,
    }
}

fn detection_ref(index: usize, det: &ScoredSep, outcome: Outcome) -> DetectionRef {
    DetectionRef {
        index,
        x: det.x,
        y: det.y,
        score: det.score,
        outcome,
    }
}
