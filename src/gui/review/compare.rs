//! Comparing the reviewed predictions (A) with a second set (B): two models, or a model and an
//! older run of it. B is ranked and evaluated at the same distance and cut-off as A, by the same
//! code; its PR curve and Table I rows go beside A's, and every frame both predicted gets the
//! errors each makes that the other does not ([`crate::evaluation::disagreement`]).

use std::collections::{BTreeMap, HashMap};

use crate::evaluation::{Disagreement, FrameErrors, disagreement, frame_errors};

use super::super::app::Workbench;
use super::current::outcomes_of;
use super::{InputKey, Outcomes, SequenceReview, SourceChoice, Table, TableRow};

/// The second predictions set of a comparison, kept current like the reviewed one.
pub struct Comparison {
    pub source: SourceChoice,
    /// B's ranking of the sequence on screen.
    pub sequence: Option<SequenceReview>,
    /// B's outcomes at the review's distance and cut-off, and its curves.
    pub outcomes: Option<Outcomes>,
    table: Option<Table>,
    /// Per frame both sets predicted (by index in the sequence): what their errors do not share.
    pub frames: BTreeMap<usize, Disagreement>,
    /// The inputs `frames` was computed from: A's key, B's key, (distance, cut-off).
    frames_key: Option<(InputKey, InputKey, (f64, f64))>,
}

impl Comparison {
    fn new(source: SourceChoice) -> Self {
        Self {
            source,
            sequence: None,
            outcomes: None,
            table: None,
            frames: BTreeMap::new(),
            frames_key: None,
        }
    }

    /// B's Table I rows, as last computed.
    pub fn table(&self) -> Option<Result<&[TableRow], &str>> {
        self.table
            .as_ref()
            .map(|t| t.rows.as_deref().map_err(String::as_str))
    }

    /// The errors over the sequence that A makes alone and those B makes alone, each as (false
    /// negatives, false positives).
    pub fn totals(&self) -> ((usize, usize), (usize, usize)) {
        self.frames.values().fold(((0, 0), (0, 0)), |(a, b), d| {
            let (da, db) = (d.only_a(), d.only_b());
            ((a.0 + da.0, a.1 + da.1), (b.0 + db.0, b.1 + db.1))
        })
    }

    /// The frames where the two disagree, most disagreements first.
    pub fn frames_by_disagreement(&self) -> Vec<(usize, &Disagreement)> {
        let mut list: Vec<(usize, &Disagreement)> = self
            .frames
            .iter()
            .filter(|(_, d)| d.count() > 0)
            .map(|(&f, d)| (f, d))
            .collect();
        list.sort_by_key(|&(f, d)| (std::cmp::Reverse(d.count()), f));
        list
    }
}

/// The errors of each frame of a ranked and evaluated sequence, by index in the sequence.
fn errors_by_frame(seq: &SequenceReview, out: &Outcomes) -> HashMap<usize, FrameErrors> {
    seq.frames
        .iter()
        .copied()
        .zip(frame_errors(&out.evaluation, seq.review.frames()))
        .collect()
}

impl Workbench {
    /// The comparison, when one is chosen and computed.
    pub fn comparison(&self) -> Option<&Comparison> {
        self.review.comparison.as_ref()
    }

    /// Chooses the predictions to compare the reviewed ones with (`None`: no comparison).
    pub fn set_review_compare(&mut self, source: Option<SourceChoice>) {
        self.review.compare = source;
    }

    /// Keeps the comparison current: B ranked, evaluated at the sliders' cut-off, its table, and
    /// the per-frame disagreements. Called by [`Workbench::update_review`] after A is current.
    pub(super) fn update_model_comparison(&mut self) {
        let Some(source) = self.review.compare.filter(|&b| b != self.review.source) else {
            self.review.comparison = None;
            return;
        };
        let mut c = self
            .review
            .comparison
            .take()
            .filter(|c| c.source == source)
            .unwrap_or_else(|| Comparison::new(source));
        let key = self.input_key(source);
        if c.sequence.as_ref().is_none_or(|s| s.key != key) {
            c.sequence = self.rank_sequence(key.clone());
        }
        let at = (self.review.threshold_px, self.review.min_score);
        if c.outcomes
            .as_ref()
            .is_none_or(|o| o.at != at || o.key != key)
        {
            let gsd = self.doc.as_ref().and_then(|d| d.dataset.meta.gsd_mm_per_px);
            c.outcomes = c
                .sequence
                .as_ref()
                .and_then(|seq| outcomes_of(seq, at, gsd));
        }
        let table_key = (
            key.source,
            key.source_revision,
            key.annotations_revision,
            key.all_frames,
        );
        if c.table.as_ref().is_none_or(|t| t.key != table_key) {
            c.table = Some(self.table(table_key));
        }
        let a_key = self.review.sequence.as_ref().map(|s| s.key.clone());
        let frames_key = a_key.map(|a| (a, key, at));
        if c.frames_key != frames_key {
            c.frames = self.disagreements(&c, at.0);
            c.frames_key = frames_key;
        }
        self.review.comparison = Some(c);
    }

    /// Per frame that A and B both have in their reviews, what their errors do not share.
    fn disagreements(&self, c: &Comparison, threshold_px: f64) -> BTreeMap<usize, Disagreement> {
        let (Some(seq_a), Some(out_a), Some(seq_b), Some(out_b)) = (
            &self.review.sequence,
            &self.review.outcomes,
            &c.sequence,
            &c.outcomes,
        ) else {
            return BTreeMap::new();
        };
        let b = errors_by_frame(seq_b, out_b);
        errors_by_frame(seq_a, out_a)
            .into_iter()
            .filter_map(|(f, a)| Some((f, disagreement(&a, b.get(&f)?, threshold_px))))
            .collect()
    }
}
