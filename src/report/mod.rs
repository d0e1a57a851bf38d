//! Evaluation reports: AP, MAD and PR curves per sequence and pooled, merged plants, as the files `stemmark eval` writes.
//!
//! [`build_report`] evaluates every sequence and all frames pooled ("overall") at the table
//! threshold and at each curve threshold (DESIGN §4.4; the rule is in [`crate::evaluation`]), and
//! lists the annotated SEP pairs that a single detection merged (see [`merge`]).
//! [`write_report`] writes `report.json`, `report.csv`, the PR curves (`pr_curves.png`,
//! `pr_curves.svg`, laid out like the paper's Fig. 5) and the summary table (`table.png`,
//! `table.svg`, like its Table I), each file atomically.

pub mod merge;
pub(crate) mod plot;
mod write;

pub use merge::{MergeKind, MergedPair};
pub use write::{
    CSV_HEADER, PR_CURVES_PNG, PR_CURVES_SVG, REPORT_CSV, REPORT_JSON, TABLE_PNG, TABLE_SVG,
    write_report,
};

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::evaluation::{
    Distance, DistanceError, Evaluation, EvaluationError, FrameInput, FrameInputError,
    OperatingPoint, PrPoint, best_f1, evaluate, evaluate_thresholds, valid_gsd,
};

/// Name of the pooled row in the JSON, CSV, table and plots.
pub const OVERALL: &str = "overall";

/// What `report.json` declares itself to be, and its version.
pub const REPORT_FORMAT: &str = "stemmark-evaluation-report";
pub const REPORT_VERSION: u32 = 1;

/// One sequence's frames: their names (for the report) and their annotations and detections.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SequenceInput {
    /// Sequence id, e.g. `A-W4`.
    pub id: String,
    /// One name per frame (the image file's stem), in the order of `frames`.
    pub frame_names: Vec<String>,
    pub frames: Vec<FrameInput>,
}

/// Everything a report is built from.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportInput {
    pub dataset_name: String,
    /// Millimetres per full-resolution pixel; without it the report gives pixels only.
    pub gsd_mm_per_px: Option<f64>,
    pub sequences: Vec<SequenceInput>,
    /// One PR curve per threshold (the paper's Fig. 5).
    pub curve_thresholds: Vec<Distance>,
    /// The threshold of the summary table (the paper's Table I) and of the merge search.
    pub table_threshold: Distance,
}

/// A threshold as given and in both units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Threshold {
    /// As given, with its unit (`3.6mm`, `12px`).
    pub distance: Distance,
    pub px: f64,
    /// With a ground sampling distance only.
    pub mm: Option<f64>,
}

/// The counts and scores at one threshold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub threshold: Threshold,
    pub ap: f64,
    pub mad_px: Option<f64>,
    /// With a ground sampling distance only.
    pub mad_mm: Option<f64>,
    pub tp: usize,
    pub fp: usize,
    #[serde(rename = "fn")]
    pub fn_count: usize,
    pub ignored: usize,
    pub n_gt: usize,
    pub n_detections: usize,
    /// The cut-off of highest F1 ([`crate::evaluation::best_f1`]); none without a true positive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_f1: Option<OperatingPoint>,
}

/// A PR curve: the summary at its threshold and one point per detection not ignored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    #[serde(flatten)]
    pub summary: Summary,
    pub points: Vec<PrPoint>,
}

/// One sequence, or all frames pooled ([`OVERALL`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceReport {
    pub sequence: String,
    pub n_frames: usize,
    /// Certain SEPs.
    pub n_gt: usize,
    pub n_uncertain: usize,
    pub n_detections: usize,
    /// AP and MAD at the table threshold: one row of the paper's Table I.
    pub table: Summary,
    /// One per curve threshold, in the order given.
    pub curves: Vec<Curve>,
    /// Merged SEP pairs at the table threshold (listed in [`Report::merged`]).
    pub merged_count: usize,
}

/// What `report.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub format: String,
    pub version: u32,
    pub dataset_name: String,
    pub gsd_mm_per_px: Option<f64>,
    pub table_threshold: Threshold,
    pub curve_thresholds: Vec<Threshold>,
    pub sequences: Vec<SequenceReport>,
    pub overall: SequenceReport,
    /// SEP pairs merged by one detection, per sequence and frame, at the table threshold.
    pub merged: Vec<MergedPair>,
}

/// Why a report could not be built or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("there is no sequence to evaluate")]
    NoSequences,
    #[error(
        "sequence {sequence}: {names} frame names for {frames} frames; give one name per frame"
    )]
    FrameNames {
        sequence: String,
        names: usize,
        frames: usize,
    },
    #[error("{which} `{distance}`: {problem}")]
    Threshold {
        which: &'static str,
        distance: Distance,
        problem: DistanceError,
    },
    #[error("sequence {sequence}, frame {frame}: {problem}")]
    BadFrame {
        sequence: String,
        frame: String,
        problem: FrameInputError,
    },
    #[error("{0}")]
    Evaluation(EvaluationError),
    #[error("could not draw {what}: {message}")]
    Plot { what: &'static str, message: String },
    #[error("could not serialize the report: {0}")]
    Serialize(String),
    #[error("could not write {what}: {source}: {}", path.display())]
    Write {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
}

impl Threshold {
    fn new(
        distance: Distance,
        gsd_mm_per_px: Option<f64>,
        which: &'static str,
    ) -> Result<Self, ReportError> {
        let px = distance
            .to_px(gsd_mm_per_px)
            .map_err(|problem| ReportError::Threshold {
                which,
                distance,
                problem,
            })?;
        Ok(Self {
            distance,
            px,
            mm: distance.to_mm(gsd_mm_per_px),
        })
    }
}

/// Evaluates every sequence and all of them pooled, at the table and the curve thresholds.
///
/// Refuses a report without sequences, a sequence whose frame names do not match its frames, a
/// threshold in mm without a ground sampling distance, and non-finite coordinates or scores
/// (naming the sequence and frame).
pub fn build_report(input: &ReportInput) -> Result<Report, ReportError> {
    if input.sequences.is_empty() {
        return Err(ReportError::NoSequences);
    }
    let gsd = valid_gsd(input.gsd_mm_per_px);
    let table_threshold = Threshold::new(input.table_threshold, gsd, "the table threshold")?;
    let curve_thresholds = input
        .curve_thresholds
        .iter()
        .map(|&d| Threshold::new(d, gsd, "a curve threshold"))
        .collect::<Result<Vec<_>, _>>()?;
    for sequence in &input.sequences {
        if sequence.frame_names.len() != sequence.frames.len() {
            return Err(ReportError::FrameNames {
                sequence: sequence.id.clone(),
                names: sequence.frame_names.len(),
                frames: sequence.frames.len(),
            });
        }
        for (frame, name) in sequence.frames.iter().zip(&sequence.frame_names) {
            frame.validate().map_err(|problem| ReportError::BadFrame {
                sequence: sequence.id.clone(),
                frame: name.clone(),
                problem,
            })?;
        }
    }
    let curve_px: Vec<f64> = curve_thresholds.iter().map(|t| t.px).collect();
    let run = |frames: &[FrameInput]| -> Result<(Evaluation, Vec<Evaluation>), ReportError> {
        let at_table = evaluate(frames, table_threshold.px).map_err(ReportError::Evaluation)?;
        let curves = evaluate_thresholds(frames, &curve_px).map_err(ReportError::Evaluation)?;
        Ok((at_table, curves))
    };

    let mut sequences = Vec::with_capacity(input.sequences.len());
    let mut merged = Vec::new();
    for sequence in &input.sequences {
        let (at_table, curves) = run(&sequence.frames)?;
        let pairs = merge::find_merged(sequence, &at_table, gsd);
        sequences.push(sequence_report(
            &sequence.id,
            &sequence.frames,
            (&at_table, &curves),
            (&table_threshold, &curve_thresholds),
            gsd,
            pairs.len(),
        ));
        merged.extend(pairs);
    }

    // Pooling changes the ranking across frames but no detection's outcome (it competes only
    // within its frame), so the merged pairs of the sequences are those of the pool.
    let pooled: Vec<FrameInput> = input
        .sequences
        .iter()
        .flat_map(|s| s.frames.iter().cloned())
        .collect();
    let (at_table, curves) = run(&pooled)?;
    let overall = sequence_report(
        OVERALL,
        &pooled,
        (&at_table, &curves),
        (&table_threshold, &curve_thresholds),
        gsd,
        merged.len(),
    );

    Ok(Report {
        format: REPORT_FORMAT.to_owned(),
        version: REPORT_VERSION,
        dataset_name: input.dataset_name.clone(),
        gsd_mm_per_px: gsd,
        table_threshold,
        curve_thresholds,
        sequences,
        overall,
        merged,
    })
}

fn sequence_report(
    name: &str,
    frames: &[FrameInput],
    (at_table, curves): (&Evaluation, &[Evaluation]),
    (table_threshold, curve_thresholds): (&Threshold, &[Threshold]),
    gsd: Option<f64>,
    merged_count: usize,
) -> SequenceReport {
    let summary = |e: &Evaluation, threshold: Threshold| Summary {
        threshold,
        ap: e.ap,
        mad_px: e.mad_px,
        mad_mm: e.mad_px.zip(gsd).map(|(mad, gsd)| mad * gsd),
        tp: e.tp,
        fp: e.fp,
        fn_count: e.fn_count,
        ignored: e.ignored,
        n_gt: e.n_gt,
        n_detections: e.n_detections,
        best_f1: best_f1(&e.curve),
    };
    SequenceReport {
        sequence: name.to_owned(),
        n_frames: frames.len(),
        n_gt: frames.iter().map(|f| f.gt.len()).sum(),
        n_uncertain: frames.iter().map(|f| f.uncertain.len()).sum(),
        n_detections: frames.iter().map(|f| f.detections.len()).sum(),
        table: summary(at_table, *table_threshold),
        curves: curves
            .iter()
            .zip(curve_thresholds)
            .map(|(e, t)| Curve {
                summary: summary(e, *t),
                points: e.curve.clone(),
            })
            .collect(),
        merged_count,
    }
}

#[cfg(test)]
mod tests;

/// The summary table as plain text for a terminal, laid out like the paper's Table I:
/// one row per sequence and one for all of them pooled, at the table threshold.
pub fn summary_table(report: &Report) -> String {
    let threshold = &report.table_threshold;
    let at = match threshold.mm {
        Some(mm) => format!(
            "{} px = {} mm",
            write::number(threshold.px),
            write::number(mm)
        ),
        None => format!("{} px", write::number(threshold.px)),
    };
    let mut out = format!("{} at {at}\n", report.dataset_name);
    out.push_str(&format!(
        "{:<10} {:>6} {:>6} {:>7} {:>8} {:>8} {:>6} {:>6} {:>6} {:>7}\n",
        "sequence", "frames", "SEPs", "AP", "MAD px", "MAD mm", "TP", "FP", "FN", "merged"
    ));
    let fmt = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"));
    for seq in report.sequences.iter().chain([&report.overall]) {
        let t = &seq.table;
        out.push_str(&format!(
            "{:<10} {:>6} {:>6} {:>7.3} {:>8} {:>8} {:>6} {:>6} {:>6} {:>7}\n",
            seq.sequence,
            seq.n_frames,
            seq.n_gt,
            t.ap,
            fmt(t.mad_px),
            fmt(t.mad_mm),
            t.tp,
            t.fp,
            t.fn_count,
            seq.merged_count
        ));
    }
    out
}
