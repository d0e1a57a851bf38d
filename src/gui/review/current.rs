//! Keeping the review current: the sequence on screen ranked once per change of its annotations
//! or predictions, the outcomes at the sliders' cut-off, and the per-sequence table.

use crate::annotate::FrameKey;
use crate::evaluation::{
    Distance, FrameInput, Review, default_curve_thresholds, default_table_threshold,
};
use crate::report::{ReportInput, SequenceInput, build_report};

use super::super::app::Workbench;
use super::{
    CountedFrames, CurveAt, InputKey, Outcomes, SequenceReview, SourceChoice, Table, TableKey,
    TableRow,
};

impl Workbench {
    /// Sets the thresholds of a newly opened dataset, and recomputes what is stale. Called once
    /// per UI frame, after the actions.
    pub(in crate::gui) fn update_review(&mut self, ctx: &egui::Context) {
        let Some(doc) = &self.doc else {
            return;
        };
        if self.review.defaults_for.as_ref() != Some(&doc.dataset.root) {
            let gsd = doc.dataset.meta.gsd_mm_per_px;
            self.review.threshold_px = default_table_threshold(gsd).to_px(gsd).unwrap_or(40.0);
            self.review.defaults_for = Some(doc.dataset.root.clone());
        }
        if !self.review.open {
            return;
        }
        self.update_compare_candidates();
        let key = self.input_key(self.review.source);
        if self.review.sequence.as_ref().is_none_or(|s| s.key != key) {
            self.review.sequence = self.rank_sequence(key.clone());
            self.review.walk = None;
        }
        let at = (self.review.threshold_px, self.review.min_score);
        let stale = self
            .review
            .outcomes
            .as_ref()
            .is_none_or(|o| o.at != at || o.key != key);
        if stale {
            self.review.outcomes = self.review.sequence.as_ref().and_then(|seq| {
                let gsd = self.doc.as_ref()?.dataset.meta.gsd_mm_per_px;
                outcomes_of(seq, at, gsd)
            });
        }
        let table_key = (
            key.source,
            key.source_revision,
            key.annotations_revision,
            key.all_frames,
        );
        if self
            .review
            .table
            .as_ref()
            .is_none_or(|t| t.key != table_key)
        {
            self.review.table = Some(self.table(table_key));
        }
        self.update_model_comparison();
        self.update_gallery(ctx);
    }

    /// What identifies the inputs of `source`'s ranking of the sequence on screen.
    pub(super) fn input_key(&self, source: SourceChoice) -> InputKey {
        InputKey {
            source,
            source_revision: self.source_revision(source),
            sequence: self.current.0,
            annotations_revision: self.doc.as_ref().map_or(0, |d| d.revision()),
            all_frames: self.review.all_frames,
        }
    }

    fn source_revision(&self, source: SourceChoice) -> u64 {
        match source {
            SourceChoice::Model => self.model.revision(),
            SourceChoice::Folder(i) => i as u64,
        }
    }

    /// The frames of a sequence that count (annotated, unless all frames; predicted by the
    /// key's source), ranked.
    pub(super) fn rank_sequence(&self, key: InputKey) -> Option<SequenceReview> {
        let doc = self.doc.as_ref()?;
        let sequence = doc.dataset.sequences.get(key.sequence)?;
        let counted = self.counted_frames(key.source, key.sequence, key.all_frames);
        let (frames, inputs) = counted.frames.into_iter().unzip();
        let review = Review::new(inputs)
            .map_err(|e| tracing::warn!("review of {}: {e}", sequence.id()))
            .ok()?;
        Some(SequenceReview {
            key,
            review,
            frames,
            n_frames: sequence.frames.len(),
            not_annotated: counted.not_annotated,
            not_predicted: counted.not_predicted,
        })
    }

    /// The frames of sequence `seq` that the review counts, with their evaluation input: loaded
    /// and annotated (done or reviewed, unless `all_frames`), and predicted by `source`. The
    /// sequence review and the table select frames alike through this.
    fn counted_frames(&self, source: SourceChoice, seq: usize, all_frames: bool) -> CountedFrames {
        let mut counted = CountedFrames::default();
        let Some(sequence) = self.doc.as_ref().and_then(|d| d.dataset.sequences.get(seq)) else {
            return counted;
        };
        for (i, frame) in sequence.frames.iter().enumerate() {
            let fk = FrameKey::new(sequence.id(), &frame.name);
            let annotation = self
                .doc
                .as_ref()
                .and_then(|d| d.loaded_annotation(&fk))
                .filter(|a| all_frames || a.status.is_annotated());
            let Some(annotation) = annotation else {
                counted.not_annotated += 1;
                continue;
            };
            let Some(seps) = self.review_seps_of(source, &fk) else {
                counted.not_predicted += 1;
                continue;
            };
            counted
                .frames
                .push((i, FrameInput::from_annotation(annotation, seps)));
        }
        counted
    }

    /// Table I over every sequence with frames counted for the key's source, by `stemmark
    /// eval`'s code.
    pub(super) fn table(&self, key: TableKey) -> Table {
        let Some(doc) = &self.doc else {
            return Table {
                key,
                rows: Ok(Vec::new()),
                threshold: String::new(),
            };
        };
        let gsd = doc.dataset.meta.gsd_mm_per_px;
        let mut sequences = Vec::new();
        for (s, sequence) in doc.dataset.sequences.iter().enumerate() {
            let counted = self.counted_frames(key.0, s, key.3);
            let (frame_names, frames) = counted
                .frames
                .into_iter()
                .map(|(i, input)| {
                    let name = sequence.frames.get(i).map(|f| f.name.clone());
                    (name.unwrap_or_default(), input)
                })
                .unzip();
            let input = SequenceInput {
                id: sequence.id().to_owned(),
                frame_names,
                frames,
                not_predicted: counted.not_predicted,
            };
            sequences.push(input);
        }
        let table_threshold = default_table_threshold(gsd);
        let threshold = table_threshold.to_string();
        if sequences.iter().all(|s| s.frames.is_empty()) {
            return Table {
                key,
                rows: Ok(Vec::new()),
                threshold,
            };
        }
        let input = ReportInput {
            dataset_name: doc.name().to_owned(),
            gsd_mm_per_px: gsd,
            sequences,
            curve_thresholds: Vec::new(),
            table_threshold,
            cut_off: None,
        };
        let rows = build_report(&input)
            .map_err(|e| e.to_string())
            .map(|report| {
                report
                    .sequences
                    .iter()
                    .chain(std::iter::once(&report.overall))
                    .map(|s| TableRow {
                        sequence: s.sequence.clone(),
                        n_frames: s.n_frames,
                        n_gt: s.n_gt,
                        n_not_predicted: s.n_not_predicted,
                        ap: s.table.ap,
                        mad_px: s.table.mad_px,
                        mad_mm: s.table.mad_mm,
                    })
                    .collect()
            });
        Table {
            key,
            rows,
            threshold,
        }
    }
}

impl Workbench {
    /// The `stemmark eval` arguments (after the program's name) that give the panel's counts
    /// for the sequence on screen at its distance and cut-off, and its Table I's rows: the
    /// dataset, the predictions folder (an opened one, or the model's cache in the dataset),
    /// the sequence, the distance in pixels and the cut-off. None where the predictions are not
    /// on disk (the model in use on a read-only dataset).
    pub fn review_eval_args(&self) -> Option<Vec<String>> {
        let doc = self.doc.as_ref()?;
        let sequence = doc.dataset.sequences.get(self.current.0)?;
        let predictions = match self.review.source {
            SourceChoice::Model => {
                if doc.dataset.is_read_only() {
                    return None;
                }
                let key = &self.model()?.cache_key;
                crate::predictions::cache::model_cache_dir(&doc.dataset.root, key)
            }
            SourceChoice::Folder(i) => self.review.folders.get(i)?.dir.clone(),
        };
        let mut args = vec![
            "eval".to_owned(),
            doc.dataset.root.display().to_string(),
            predictions.display().to_string(),
            "--sequence".to_owned(),
            sequence.id().to_owned(),
            "--table-threshold".to_owned(),
            // Rust prints the shortest text that reads back as the same number.
            self.review.threshold_px.to_string(),
            "--cut-off".to_owned(),
            self.review.min_score.to_string(),
        ];
        if self.review.all_frames {
            args.push("--all-frames".to_owned());
        }
        Some(args)
    }
}

/// `args` as one shell command line, each word quoted where the shell would split or expand it.
pub(super) fn shell_line(program: &str, args: &[String]) -> String {
    let quote = |word: &str| {
        let plain = !word.is_empty()
            && word
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./:=+,@%".contains(c));
        if plain {
            word.to_owned()
        } else {
            format!("'{}'", word.replace('\'', r"'\''"))
        }
    };
    std::iter::once(program)
        .chain(args.iter().map(String::as_str))
        .map(quote)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The outcomes of a ranked sequence at (threshold, cut-off), and its curves: the default
/// thresholds and the chosen one.
pub(super) fn outcomes_of(
    seq: &SequenceReview,
    at: (f64, f64),
    gsd: Option<f64>,
) -> Option<Outcomes> {
    let (threshold_px, min_score) = at;
    let mut labelled: Vec<(String, f64)> = default_curve_thresholds(gsd)
        .into_iter()
        .filter_map(|d: Distance| Some((d.to_string(), d.to_px(gsd).ok()?)))
        .collect();
    if !labelled.iter().any(|(_, px)| *px == threshold_px) {
        let label = match gsd.filter(|g| g.is_finite() && *g > 0.0) {
            Some(g) => format!("{:.1}mm (chosen)", threshold_px * g),
            None => format!("{threshold_px:.0}px (chosen)"),
        };
        labelled.push((label, threshold_px));
    }
    let thresholds: Vec<f64> = labelled.iter().map(|(_, px)| *px).collect();
    let slid = seq
        .review
        .slide(threshold_px, min_score, &thresholds)
        .ok()?;
    let counts = slid
        .counts
        .into_iter()
        .zip(&seq.frames)
        .map(|(c, &f)| (f, c))
        .collect();
    let curves = labelled
        .into_iter()
        .zip(slid.curves)
        .map(|((label, threshold_px), evaluation)| CurveAt {
            label,
            threshold_px,
            evaluation,
        })
        .collect();
    Some(Outcomes {
        at,
        key: seq.key.clone(),
        evaluation: slid.evaluation,
        counts,
        curves,
    })
}

#[cfg(test)]
mod tests {
    use super::shell_line;

    #[test]
    fn a_shell_line_quotes_only_what_needs_it() {
        let args = ["eval", "/data/my field", "it's", "--cut-off", "0.479"].map(String::from);
        assert_eq!(
            shell_line("stemmark", &args),
            r"stemmark eval '/data/my field' 'it'\''s' --cut-off 0.479"
        );
    }
}
