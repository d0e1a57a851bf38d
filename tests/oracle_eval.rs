//! The evaluation (DESIGN §4.4) against every oracle case in `tests/fixtures/oracle/eval/`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.

use std::path::PathBuf;

use serde::Deserialize;
use stemmark::dataset::model::ScoredSep;
use stemmark::evaluation::{FrameInput, evaluate, evaluate_thresholds};
use stemmark::geometry::Point;

const TOLERANCE: f64 = 1e-6;

#[derive(Deserialize)]
struct Case {
    threshold_px: f64,
    frames: Vec<CaseFrame>,
    expected: Expected,
}

#[derive(Deserialize)]
struct CaseFrame {
    gt: Vec<[f64; 2]>,
    uncertain: Vec<[f64; 2]>,
    det: Vec<[f64; 3]>,
}

#[derive(Deserialize)]
struct Expected {
    ap: f64,
    /// NaN in the file (no true positive), read as null.
    mad: Option<f64>,
    tp: usize,
    fp: usize,
    n_gt: usize,
    precision: Vec<f64>,
    recall: Vec<f64>,
}

fn case_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/oracle/eval")
}

fn load(path: &std::path::Path) -> Case {
    let text = std::fs::read_to_string(path).unwrap();
    // The oracle writes Python's `NaN`, which JSON lacks.
    let text = text.replace("NaN", "null");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn frames(case: &Case) -> Vec<FrameInput> {
    case.frames
        .iter()
        .map(|f| FrameInput {
            gt: f.gt.iter().copied().map(Point::from).collect(),
            uncertain: f.uncertain.iter().copied().map(Point::from).collect(),
            detections: f
                .det
                .iter()
                .map(|&[x, y, score]| ScoredSep { x, y, score })
                .collect(),
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOLERANCE
}

#[test]
fn every_oracle_case_holds() {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(case_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 11, "oracle cases missing: {paths:?}");
    for path in &paths {
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let case = load(path);
        let frames = frames(&case);
        let e = evaluate(&frames, case.threshold_px).unwrap();
        let want = &case.expected;
        assert_eq!(e.tp, want.tp, "{name}: tp");
        assert_eq!(e.fp, want.fp, "{name}: fp");
        assert_eq!(e.n_gt, want.n_gt, "{name}: n_gt");
        assert_eq!(e.fn_count, want.n_gt - want.tp, "{name}: fn");
        assert!(close(e.ap, want.ap), "{name}: ap {} vs {}", e.ap, want.ap);
        match (e.mad_px, want.mad) {
            (Some(got), Some(want)) => assert!(close(got, want), "{name}: mad {got} vs {want}"),
            (None, None) => {}
            (got, want) => panic!("{name}: mad {got:?} vs {want:?}"),
        }
        assert_eq!(e.curve.len(), want.precision.len(), "{name}: curve length");
        assert_eq!(want.precision.len(), want.recall.len(), "{name}: oracle");
        for (k, point) in e.curve.iter().enumerate() {
            assert!(
                close(point.precision, want.precision[k]),
                "{name}: precision[{k}] {} vs {}",
                point.precision,
                want.precision[k]
            );
            assert!(
                close(point.recall, want.recall[k]),
                "{name}: recall[{k}] {} vs {}",
                point.recall,
                want.recall[k]
            );
        }
        assert_eq!(
            e.outcomes.len(),
            frames.iter().map(|f| f.detections.len()).sum::<usize>(),
            "{name}: one outcome per detection"
        );
        assert_eq!(e.tp + e.fp + e.ignored, e.n_detections, "{name}: counts");
    }
}

/// The four random cases share their frames; one multi-threshold call must give each case.
#[test]
fn random_cases_through_one_multi_threshold_call() {
    let names = ["t6", "t12", "t18", "t20"];
    let cases: Vec<Case> = names
        .iter()
        .map(|n| load(&case_dir().join(format!("random_12_frames_{n}.json"))))
        .collect();
    let frames = frames(&cases[0]);
    for case in &cases[1..] {
        assert_eq!(
            self::frames(case),
            frames,
            "the random cases are expected to share frames"
        );
    }
    let thresholds: Vec<f64> = cases.iter().map(|c| c.threshold_px).collect();
    let all = evaluate_thresholds(&frames, &thresholds).unwrap();
    for (e, case) in all.iter().zip(&cases) {
        assert_eq!((e.tp, e.fp), (case.expected.tp, case.expected.fp));
        assert!(close(e.ap, case.expected.ap));
    }
}
