//! The evaluation against a naive reference: O(D²) selection sort, O(D·G) nearest search by
//! explicit candidate lists, and AP by the VOC recipe with sentinels.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.

use proptest::prelude::*;

use super::*;

#[derive(Debug, PartialEq)]
struct Reference {
    outcomes: Vec<(usize, usize, Outcome)>,
    precision: Vec<f64>,
    recall: Vec<f64>,
    tp: usize,
    fp: usize,
    ignored: usize,
    ap: f64,
    mad: Option<f64>,
}

fn reference(frames: &[FrameInput], t: f64) -> Reference {
    // Rank: repeatedly take the highest score, the earliest (frame, detection) among equals.
    let mut left: Vec<(usize, usize, f64)> = Vec::new();
    for (f, frame) in frames.iter().enumerate() {
        for (d, det) in frame.detections.iter().enumerate() {
            left.push((f, d, det.score));
        }
    }
    let mut order = Vec::new();
    while !left.is_empty() {
        let mut best = 0;
        for i in 1..left.len() {
            let (bf, bd, bs) = left[best];
            let (f, d, s) = left[i];
            if s > bs || (s == bs && (f, d) < (bf, bd)) {
                best = i;
            }
        }
        order.push(left.remove(best));
    }

    let n_gt: usize = frames.iter().map(|f| f.gt.len()).sum();
    let mut taken: Vec<Vec<bool>> = frames.iter().map(|f| vec![false; f.gt.len()]).collect();
    let mut r = Reference {
        outcomes: vec![],
        precision: vec![],
        recall: vec![],
        tp: 0,
        fp: 0,
        ignored: 0,
        ap: 0.0,
        mad: None,
    };
    let mut distances = Vec::new();
    for (f, d, _) in order {
        let frame = &frames[f];
        let p = frame.detections[d].point();
        // Candidates (distance, uncertain?, index); the lexicographic minimum is the nearest.
        let mut candidates: Vec<(f64, u8, usize)> = Vec::new();
        for (i, g) in frame.gt.iter().enumerate() {
            candidates.push((p.distance(*g), 0, i));
        }
        for (i, u) in frame.uncertain.iter().enumerate() {
            candidates.push((p.distance(*u), 1, i));
        }
        candidates.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let kind = match candidates.first() {
            None => Outcome::FalsePositive,
            Some(&(dist, 1, _)) if dist <= t => Outcome::Ignored,
            Some(&(_, 1, _)) => Outcome::FalsePositive,
            Some(&(dist, _, i)) => {
                if dist <= t && !taken[f][i] {
                    taken[f][i] = true;
                    distances.push(dist);
                    Outcome::TruePositive
                } else {
                    Outcome::FalsePositive
                }
            }
        };
        match kind {
            Outcome::TruePositive => r.tp += 1,
            Outcome::FalsePositive => r.fp += 1,
            Outcome::Ignored => r.ignored += 1,
        }
        if kind != Outcome::Ignored {
            r.precision.push(r.tp as f64 / (r.tp + r.fp) as f64);
            r.recall.push(if n_gt == 0 {
                0.0
            } else {
                r.tp as f64 / n_gt as f64
            });
        }
        r.outcomes.push((f, d, kind));
    }
    if !distances.is_empty() {
        r.mad = Some(distances.iter().sum::<f64>() / distances.len() as f64);
    }
    // VOC 2010: sentinels, envelope from the right, sum where recall changes.
    if !r.precision.is_empty() {
        let mut mrec = vec![0.0];
        mrec.extend(&r.recall);
        mrec.push(1.0);
        let mut mpre = vec![0.0];
        mpre.extend(&r.precision);
        mpre.push(0.0);
        for i in (0..mpre.len() - 1).rev() {
            mpre[i] = mpre[i].max(mpre[i + 1]);
        }
        for i in 1..mrec.len() {
            if mrec[i] != mrec[i - 1] {
                r.ap += (mrec[i] - mrec[i - 1]) * mpre[i];
            }
        }
    }
    r
}

/// Coordinates on a half-pixel grid and few distinct scores, so that distance and score ties
/// and distances exactly at the threshold happen often.
fn coordinate() -> impl Strategy<Value = f64> {
    (0u8..40).prop_map(|v| f64::from(v) * 0.5)
}

fn point() -> impl Strategy<Value = Point> {
    (coordinate(), coordinate()).prop_map(|(x, y)| Point::new(x, y))
}

fn detection() -> impl Strategy<Value = ScoredSep> {
    (coordinate(), coordinate(), 0u8..6).prop_map(|(x, y, s)| ScoredSep {
        x,
        y,
        score: f64::from(s) / 5.0,
    })
}

fn frame() -> impl Strategy<Value = FrameInput> {
    (
        prop::collection::vec(point(), 0..7),
        prop::collection::vec(point(), 0..3),
        prop::collection::vec(detection(), 0..9),
    )
        .prop_map(|(gt, uncertain, detections)| FrameInput {
            gt,
            uncertain,
            detections,
        })
}

proptest! {
    #[test]
    fn matches_the_naive_reference(
        frames in prop::collection::vec(frame(), 0..5),
        thresholds in prop::collection::vec((0u8..12).prop_map(|t| f64::from(t) * 0.5), 1..4),
    ) {
        let all = evaluate_thresholds(&frames, &thresholds).unwrap();
        prop_assert_eq!(all.len(), thresholds.len());
        for (e, &t) in all.iter().zip(&thresholds) {
            let want = reference(&frames, t);
            let outcomes: Vec<(usize, usize, Outcome)> =
                e.outcomes.iter().map(|o| (o.frame, o.detection, o.kind)).collect();
            prop_assert_eq!(outcomes, want.outcomes);
            prop_assert_eq!((e.tp, e.fp, e.ignored), (want.tp, want.fp, want.ignored));
            prop_assert_eq!(e.fn_count, e.n_gt - want.tp);
            prop_assert_eq!(e.missed.len(), e.fn_count);
            let precision: Vec<f64> = e.curve.iter().map(|p| p.precision).collect();
            let recall: Vec<f64> = e.curve.iter().map(|p| p.recall).collect();
            prop_assert_eq!(precision, want.precision);
            prop_assert_eq!(recall, want.recall);
            prop_assert!((e.ap - want.ap).abs() < 1e-12, "ap {} vs {}", e.ap, want.ap);
            match (e.mad_px, want.mad) {
                (Some(a), Some(b)) => prop_assert!((a - b).abs() < 1e-12),
                (a, b) => prop_assert_eq!(a, b),
            }
        }
    }
}
