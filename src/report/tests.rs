//! Reports built from hand-made sequences and written into a temporary folder.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.

use super::*;
use crate::dataset::model::ScoredSep;
use crate::evaluation::Outcome;
use crate::geometry::Point;

fn det(x: f64, y: f64, score: f64) -> ScoredSep {
    ScoredSep { x, y, score }
}

fn pts(v: &[[f64; 2]]) -> Vec<Point> {
    v.iter().copied().map(Point::from).collect()
}

fn frame(gt: &[[f64; 2]], uncertain: &[[f64; 2]], dets: &[[f64; 3]]) -> FrameInput {
    FrameInput {
        gt: pts(gt),
        uncertain: pts(uncertain),
        detections: dets.iter().map(|d| det(d[0], d[1], d[2])).collect(),
    }
}

/// Two sequences at 0.3 mm/px, table threshold 3.6 mm = 12 px:
/// - `A-W4` frame `a0`: two TPs, one detection ignored near an uncertain SEP, one FP far away;
///   `a1`: one detection 5 px from one SEP and 15 px from its neighbour (merged: taken by the
///   neighbour); `a2`: a miss 40 px from the nearest detection (not a merge).
/// - `B-W5` frame `b0`: one detection 15 px from each of two SEPs (merged: between the two);
///   `b1`: an isolated miss and a far FP.
fn input() -> ReportInput {
    let a = SequenceInput {
        id: "A-W4".to_owned(),
        frame_names: vec!["a0".to_owned(), "a1".to_owned(), "a2".to_owned()],
        frames: vec![
            frame(
                &[[100.0, 100.0], [200.0, 100.0]],
                &[[300.0, 300.0]],
                &[
                    [101.0, 100.0, 0.9],
                    [205.0, 100.0, 0.8],
                    [301.0, 300.0, 0.7],
                    [500.0, 500.0, 0.6],
                ],
            ),
            frame(
                &[[100.0, 100.0], [120.0, 100.0]],
                &[],
                &[[105.0, 100.0, 0.9]],
            ),
            frame(
                &[[100.0, 100.0], [140.0, 100.0]],
                &[],
                &[[100.0, 100.0, 0.5]],
            ),
        ],
        not_predicted: 0,
    };
    let b = SequenceInput {
        id: "B-W5".to_owned(),
        frame_names: vec!["b0".to_owned(), "b1".to_owned()],
        frames: vec![
            frame(
                &[[100.0, 100.0], [130.0, 100.0]],
                &[],
                &[[115.0, 100.0, 0.5]],
            ),
            frame(&[[500.0, 500.0]], &[], &[[50.0, 50.0, 0.3]]),
        ],
        not_predicted: 0,
    };
    ReportInput {
        dataset_name: "demo".to_owned(),
        gsd_mm_per_px: Some(0.3),
        sequences: vec![a, b],
        curve_thresholds: vec![Distance::Mm(1.5), Distance::Mm(3.6)],
        table_threshold: Distance::Mm(3.6),
        cut_off: None,
    }
}

#[test]
fn counts_per_sequence_and_pooled() {
    let report = build_report(&input()).unwrap();
    assert_eq!(report.table_threshold.px, 3.6 / 0.3);
    let [a, b] = &report.sequences[..] else {
        panic!("two sequences")
    };
    let t = &a.table;
    assert_eq!((t.tp, t.fp, t.fn_count, t.ignored, t.n_gt), (4, 1, 2, 1, 6));
    assert_eq!((a.n_frames, a.n_uncertain, a.n_detections), (3, 1, 6));
    assert_eq!(a.merged_count, 1);
    let t = &b.table;
    assert_eq!((t.tp, t.fp, t.fn_count, t.ignored, t.n_gt), (0, 2, 3, 0, 3));
    assert_eq!(t.mad_px, None);
    assert_eq!(b.merged_count, 1);
    let o = &report.overall;
    assert_eq!(o.sequence, OVERALL);
    assert_eq!((o.table.tp, o.table.fp, o.table.n_gt), (4, 3, 9));
    assert_eq!(o.merged_count, 2);
    // MAD at 12 px: 1, 5, 5, 0 px in A-W4.
    let mad = a.table.mad_px.unwrap();
    assert!((mad - 11.0 / 4.0).abs() < 1e-12);
    assert!((a.table.mad_mm.unwrap() - mad * 0.3).abs() < 1e-12);
    // At 1.5 mm = 5 px the detection at 5 px still counts (inclusive).
    assert_eq!(a.curves.len(), 2);
    assert_eq!(a.curves[0].summary.tp, 4);
    assert_eq!(a.curves[0].points.len(), 5);
}

#[test]
fn a_cut_off_keeps_the_detections_scored_at_or_above_it() {
    let mut input = input();
    input.cut_off = Some(0.55);
    input.sequences[1].not_predicted = 2;
    let report = build_report(&input).unwrap();
    assert_eq!(report.cut_off, Some(0.55));
    let [a, b] = &report.sequences[..] else {
        panic!("two sequences")
    };
    // a2's only detection (0.5) is cut: its SEP turns from found to missed.
    let t = &a.table;
    assert_eq!((t.tp, t.fp, t.fn_count, t.ignored), (3, 1, 3, 1));
    assert_eq!(a.n_detections, 5);
    let t = &b.table;
    assert_eq!((t.tp, t.fp, t.fn_count), (0, 0, 3));
    assert_eq!((b.n_not_predicted, report.overall.n_not_predicted), (2, 2));
    let o = &report.overall.table;
    assert_eq!((o.tp, o.fp, o.fn_count), (3, 1, 6));
    assert!(summary_table(&report).contains("score cut-off 0.55"));
    assert!(summary_table(&report).contains("2 annotated frames without predictions left out"));

    input.cut_off = Some(f64::NAN);
    assert!(matches!(build_report(&input), Err(ReportError::CutOff(_))));
}

#[test]
fn merged_pairs_follow_the_rule() {
    let report = build_report(&input()).unwrap();
    let [taken, between] = &report.merged[..] else {
        panic!("two merged pairs: {:#?}", report.merged)
    };
    assert_eq!(
        (taken.sequence.as_str(), taken.frame.as_str()),
        ("A-W4", "a1")
    );
    assert_eq!(taken.kind, MergeKind::TakenByNeighbour);
    assert_eq!((taken.missed.index, taken.other.index), (1, 0));
    assert_eq!(taken.distance_px, 20.0);
    assert!((taken.distance_mm.unwrap() - 6.0).abs() < 1e-12);
    assert_eq!(taken.detection.outcome, Outcome::TruePositive);
    assert_eq!((taken.detection.x, taken.detection.y), (105.0, 100.0));

    assert_eq!(
        (between.sequence.as_str(), between.frame.as_str()),
        ("B-W5", "b0")
    );
    assert_eq!(between.kind, MergeKind::Between);
    assert_eq!((between.missed.index, between.other.index), (0, 1));
    assert_eq!(between.detection.outcome, Outcome::FalsePositive);
}

#[test]
fn writes_and_reads_back_every_file() {
    let report = build_report(&input()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let written = write_report(&report, &out).unwrap();
    let names: Vec<String> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "report.json",
            "report.csv",
            "pr_curves.png",
            "pr_curves.svg",
            "table.png",
            "table.svg"
        ]
    );
    // No temporary files left behind.
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 6);

    let json: Report =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json, report);
    let raw: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(raw["table_threshold"]["distance"], "3.6mm");
    assert_eq!(raw["sequences"][0]["table"]["fn"], 2);
    assert_eq!(raw["merged"][1]["kind"], "between");

    let mut csv = csv::Reader::from_path(out.join("report.csv")).unwrap();
    assert_eq!(
        csv.headers().unwrap().iter().collect::<Vec<_>>(),
        CSV_HEADER
    );
    let rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 3 * 3);
    let a_table = &rows[0];
    assert_eq!(&a_table[0], "A-W4");
    assert_eq!(&a_table[1], "table");
    assert_eq!(&a_table[2], "3.6mm");
    assert_eq!(&a_table[3], "12");
    assert_eq!(&a_table[4], "3.6");
    assert_eq!(&a_table[8], "4");
    assert_eq!(&a_table[14], "1");
    assert_eq!(&rows[1][1], "curve");
    assert_eq!(&rows[1][3], "5");
    assert_eq!(&rows[1][14], "");
    let b_table = &rows[3];
    assert_eq!((&b_table[0], &b_table[6], &b_table[7]), ("B-W5", "", ""));
    assert_eq!(&rows[6][0], OVERALL);
    assert_eq!(&rows[6][14], "2");

    let png = image::open(out.join("pr_curves.png")).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (3 * 440, 400 + 44));
    assert!(png.pixels().any(|p| p.0 != [255, 255, 255]));
    let svg = std::fs::read_to_string(out.join("pr_curves.svg")).unwrap();
    for name in ["A-W4", "B-W5", OVERALL, "Recall", "Precision", "AP"] {
        assert!(svg.contains(name), "{name} missing from the SVG");
    }
    let table = image::open(out.join("table.png")).unwrap();
    assert!(table.width() > 0);
    let svg = std::fs::read_to_string(out.join("table.svg")).unwrap();
    for name in ["A-W4", "B-W5", OVERALL, "MAD mm", "Merged"] {
        assert!(svg.contains(name), "{name} missing from the table");
    }
}

#[test]
fn a_single_sequence_without_gsd_gives_pixels_only() {
    let mut input = input();
    input.sequences.truncate(1);
    input.gsd_mm_per_px = None;
    input.curve_thresholds = crate::evaluation::default_curve_thresholds(None);
    input.table_threshold = crate::evaluation::default_table_threshold(None);
    let report = build_report(&input).unwrap();
    assert_eq!(report.table_threshold.mm, None);
    assert_eq!(report.sequences[0].table.mad_mm, None);
    assert!(report.merged.iter().all(|m| m.distance_mm.is_none()));
    let dir = tempfile::tempdir().unwrap();
    write_report(&report, dir.path()).unwrap();
    let png = image::open(dir.path().join("pr_curves.png")).unwrap();
    // One panel: no pooled panel for a single sequence.
    assert_eq!(png.width(), 440);
}

#[test]
fn refusals_name_the_problem() {
    let mut no_sequences = input();
    no_sequences.sequences.clear();
    assert!(matches!(
        build_report(&no_sequences),
        Err(ReportError::NoSequences)
    ));

    let mut names = input();
    names.sequences[1].frame_names.pop();
    let message = build_report(&names).unwrap_err().to_string();
    assert!(message.contains("B-W5") && message.contains("1 frame names for 2 frames"));

    let mut no_gsd = input();
    no_gsd.gsd_mm_per_px = None;
    let message = build_report(&no_gsd).unwrap_err().to_string();
    assert!(message.contains("ground sampling distance"), "{message}");

    let mut bad = input();
    bad.sequences[1].frames[1].detections[0].score = f64::NAN;
    let message = build_report(&bad).unwrap_err().to_string();
    assert_eq!(
        message,
        "sequence B-W5, frame b1: detection 0 has a coordinate or score that is not a finite number"
    );

    let mut negative = input();
    negative.table_threshold = Distance::Px(-1.0);
    assert!(matches!(
        build_report(&negative),
        Err(ReportError::Evaluation(_))
    ));
}

#[test]
fn a_write_failure_names_the_path() {
    let report = build_report(&input()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("not-a-folder");
    std::fs::write(&blocker, b"x").unwrap();
    let message = write_report(&report, &blocker).unwrap_err().to_string();
    assert!(message.contains("not-a-folder"), "{message}");
}
