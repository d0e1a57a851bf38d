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

/// What the pooled row covers, in the words `stemmark eval` and review mode both use.
pub const OVERALL_MEANS: &str =
    "the annotated frames with predictions of the sequences above, pooled";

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
    /// Frames counted as annotated that have no predictions: left out of the evaluation, and
    /// said in the report so that a partial predictions folder is not mistaken for a whole one.
    /// A sequence with none of its frames in `frames` gets no row, only this count overall.
    pub not_predicted: usize,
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
    /// Keep only the detections scored at or above this (review mode's score cut-off); the
    /// curves and AP then cover the kept detections only.
    pub cut_off: Option<f64>,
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

/// One sequence, or all frames pooled ([`OVERALL`]): the annotated frames with predictions
/// of every sequence evaluated, as review mode's Table I pools them too.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceReport {
    pub sequence: String,
    pub n_frames: usize,
    /// Certain SEPs.
    pub n_gt: usize,
    pub n_uncertain: usize,
    pub n_detections: usize,
    /// Frames counted as annotated but without predictions, left out of `n_frames` and the
    /// scores.
    #[serde(default)]
    pub n_not_predicted: usize,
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
    /// The score cut-off the detections were cut at, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cut_off: Option<f64>,
    pub sequences: Vec<SequenceReport>,
    pub overall: SequenceReport,
    /// SEP pairs merged by one detection, per sequence and frame, at the table threshold.
    pub merged: Vec<MergedPair>,
}

/// Why a report could not be built or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("there is no frame to evaluate")]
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
    #[error("the score cut-off {0} is not a finite number")]
    CutOff(f64),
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
    if input.sequences.iter().all(|s| s.frames.is_empty()) {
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
    if let Some(cut) = input.cut_off
        && !cut.is_finite()
    {
        return Err(ReportError::CutOff(cut));
    }
    let cut = |frames: &[FrameInput]| -> Vec<FrameInput> {
        let mut frames = frames.to_vec();
        if let Some(cut_off) = input.cut_off {
            for frame in &mut frames {
                frame.detections.retain(|d| d.score >= cut_off);
            }
        }
        frames
    };
    let curve_px: Vec<f64> = curve_thresholds.iter().map(|t| t.px).collect();
    let run = |frames: &[FrameInput]| -> Result<(Evaluation, Vec<Evaluation>), ReportError> {
        let at_table = evaluate(frames, table_threshold.px).map_err(ReportError::Evaluation)?;
        let curves = evaluate_thresholds(frames, &curve_px).map_err(ReportError::Evaluation)?;
        Ok((at_table, curves))
    };

    let mut sequences = Vec::with_capacity(input.sequences.len());
    let mut merged = Vec::new();
    let mut pooled = Vec::new();
    // A sequence without a frame evaluated has no row; its frames left out count overall.
    for sequence in input.sequences.iter().filter(|s| !s.frames.is_empty()) {
        let sequence = SequenceInput {
            frames: cut(&sequence.frames),
            ..sequence.clone()
        };
        let (at_table, curves) = run(&sequence.frames)?;
        let pairs = merge::find_merged(&sequence, &at_table, gsd);
        sequences.push(sequence_report(
            (&sequence.id, sequence.not_predicted),
            &sequence.frames,
            (&at_table, &curves),
            (&table_threshold, &curve_thresholds),
            gsd,
            pairs.len(),
        ));
        merged.extend(pairs);
        pooled.extend(sequence.frames);
    }

    // Pooling changes the ranking across frames but no detection's outcome (it competes only
    // within its frame), so the merged pairs of the sequences are those of the pool.
    let (at_table, curves) = run(&pooled)?;
    let not_predicted = input.sequences.iter().map(|s| s.not_predicted).sum();
    let overall = sequence_report(
        (OVERALL, not_predicted),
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
        cut_off: input.cut_off,
        sequences,
        overall,
        merged,
    })
}

fn sequence_report(
    (name, not_predicted): (&str, usize),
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
        n_not_predicted: not_predicted,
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
    let cut = report
        .cut_off
        .map_or_else(String::new, |c| format!(", score cut-off {c}"));
    let mut out = format!("{} at {at}{cut}\n", report.dataset_name);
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
    out.push_str(&format!("{OVERALL}: {OVERALL_MEANS}"));
    if report.overall.n_not_predicted > 0 {
        out.push_str(&format!(
            "; {} annotated frames without predictions left out",
            report.overall.n_not_predicted
        ));
    }
    out.push('\n');
    out
}
