//! The review panel at the bottom of the window: the predictions reviewed, the map under the
//! outcomes, the distance and score sliders, the counts, the frames by errors, the
//! precision-recall curves and Table I.

use egui::RichText;

use super::super::actions::{Action, JobKey};
use super::super::app::Workbench;
use super::super::command::Command;
use super::super::panels::command_button;
use super::super::theme;
use super::curves::curves_ui;
use super::{ErrorFilter, NarrowTab, ReviewAction, SourceChoice};

/// Frames listed at most in the frame list of the panel.
const FRAMES_LISTED: usize = 500;

/// Below this width the review panel shows its curves or its table beside the controls, one at
/// a time, instead of all three columns.
const THREE_COLUMNS_WIDTH: f32 = 1100.0;

/// The review panel, when review mode is on; folded, only its header row. It reads the state and
/// pushes what its widgets ask for into `out`.
pub(in crate::gui) fn review_panel(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    if !app.review.open || app.document().is_none() {
        return;
    }
    if app.review.folded {
        // A panel of its own id: the unfolded panel keeps the height the user gave it.
        egui::Panel::bottom("review_folded")
            .resizable(false)
            .show(ui, |ui| header_ui(app, ui, out));
        return;
    }
    egui::Panel::bottom("review")
        .resizable(true)
        .default_size(290.0)
        .min_size(180.0)
        .show(ui, |ui| {
            header_ui(app, ui, out);
            ui.separator();
            let three_columns = ui.available_width() >= THREE_COLUMNS_WIDTH;
            let controls_width = if three_columns { 330.0 } else { 300.0 };
            egui::Panel::left("review_controls")
                .resizable(true)
                .default_size(controls_width)
                .max_size(ui.available_width() * 0.5)
                .show(ui, |ui| {
                    egui::ScrollArea::vertical()
                        .id_salt("review_controls_scroll")
                        .show(ui, |ui| controls_ui(app, ui, out));
                });
            if three_columns {
                egui::Panel::right("review_table")
                    .resizable(true)
                    .default_size(330.0)
                    .show(ui, |ui| table_scroll(app, ui));
                egui::CentralPanel::default().show(ui, |ui| curves_ui(app, ui, out));
            } else {
                egui::CentralPanel::default().show(ui, |ui| {
                    let mut tab = app.review.narrow_tab;
                    ui.horizontal(|ui| {
                        ui.selectable_value(&mut tab, NarrowTab::Curves, "Curves");
                        ui.selectable_value(&mut tab, NarrowTab::Table, "Table I");
                    });
                    if tab != app.review.narrow_tab {
                        out.push(Action::Review(ReviewAction::Tab(tab)));
                    }
                    match tab {
                        NarrowTab::Curves => curves_ui(app, ui, out),
                        NarrowTab::Table => table_scroll(app, ui),
                    }
                });
            }
        });
}

fn table_scroll(app: &Workbench, ui: &mut egui::Ui) {
    egui::ScrollArea::vertical()
        .id_salt("review_table_scroll")
        .show(ui, |ui| table_ui(app, ui));
}

fn header_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    ui.horizontal_wrapped(|ui| {
        ui.heading("Review");
        let choices: Vec<SourceChoice> = std::iter::once(SourceChoice::Model)
            .chain((0..app.review.folders.len()).map(SourceChoice::Folder))
            .collect();
        let names: Vec<String> = choices.iter().map(|&c| app.source_label(c)).collect();
        let mut source = app.review.source;
        let text = ui.label("Predictions");
        egui::ComboBox::from_id_salt("review_source")
            .selected_text(app.source_label(source))
            .width(260.0)
            .show_ui(ui, |ui| {
                for (c, name) in choices.iter().zip(&names) {
                    ui.selectable_value(&mut source, *c, name);
                }
            })
            .response
            .labelled_by(text.id);
        if source != app.review.source {
            out.push(Action::Review(ReviewAction::Source(source)));
        }
        compare_ui(app, ui, &choices, &names, out);
        let label = ui.label("Predictions folder");
        let mut folder = app.review.folder_input.clone();
        let typed = ui
            .add(
                egui::TextEdit::singleline(&mut folder)
                    .hint_text("written by stemmark predict or detect")
                    .desired_width(220.0),
            )
            .labelled_by(label.id)
            .changed();
        if typed {
            out.push(Action::Review(ReviewAction::FolderInput(folder)));
        }
        command_button(out, ui, Command::OpenPredictions);
        if app.is_running(JobKey::ReviewFolder) {
            ui.spinner();
        }
        if app.review.folded {
            let tip = Command::FoldReviewPanel.tooltip();
            if ui
                .button("Unfold review panel")
                .on_hover_text(tip)
                .clicked()
            {
                out.push(Action::Command(Command::FoldReviewPanel));
            }
        } else {
            command_button(out, ui, Command::FoldReviewPanel);
        }
        command_button(out, ui, Command::ToggleReview);
    });
}

/// "Compare with": nothing, the predictions open, then what can be opened (the dataset's cached
/// models, recent folders) and a folder picker, so that B is one choice away.
fn compare_ui(
    app: &Workbench,
    ui: &mut egui::Ui,
    choices: &[SourceChoice],
    names: &[String],
    out: &mut Vec<Action>,
) {
    let source = app.review.source;
    let current = app.review.compare.filter(|&b| b != source);
    let mut chosen: Option<ReviewAction> = None;
    let text = ui.label("Compare with");
    egui::ComboBox::from_id_salt("review_compare")
        .selected_text(current.map_or_else(|| "Nothing".to_owned(), |b| app.source_label(b)))
        .width(220.0)
        .show_ui(ui, |ui| {
            if ui.selectable_label(current.is_none(), "Nothing").clicked() {
                chosen = Some(ReviewAction::Compare(None));
            }
            for (c, name) in choices.iter().zip(names).filter(|(c, _)| **c != source) {
                if ui.selectable_label(current == Some(*c), name).clicked() {
                    chosen = Some(ReviewAction::Compare(Some(*c)));
                }
            }
            let candidates = app.compare_candidates();
            if !candidates.is_empty() {
                ui.separator();
            }
            for c in candidates {
                let entry = ui
                    .selectable_label(false, &c.label)
                    .on_hover_text(c.dir.display().to_string());
                if entry.clicked() {
                    chosen = Some(ReviewAction::CompareFolder {
                        dir: c.dir.clone(),
                        name: c.name.clone(),
                    });
                }
            }
            ui.separator();
            if ui.selectable_label(false, "Choose a folder…").clicked() {
                chosen = Some(ReviewAction::PickCompareFolder);
            }
        })
        .response
        .labelled_by(text.id)
        .on_hover_text("A second predictions set (another model, or an older run): its curve, its Table I rows and the errors only one of the two makes");
    if app.is_running(JobKey::CompareFolder) {
        ui.spinner();
    }
    if let Some(action) = chosen {
        out.push(Action::Review(action));
    }
}

fn controls_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    super::overlays::maps_ui(app, ui, out);
    ui.separator();
    let gsd = app
        .document()
        .and_then(|d| d.dataset.meta.gsd_mm_per_px)
        .filter(|g| g.is_finite() && *g > 0.0);
    // A slider that clamps always stores its value again each frame, rounded to the decimals it
    // shows: these clamp only what the user enters, and write back only when the user moves
    // them, so a cut-off set at a prediction's exact score (Best F1, a click on a curve) keeps
    // that prediction.
    let mut t = app.review.threshold_px;
    let slider = egui::Slider::new(&mut t, 1.0..=200.0)
        .logarithmic(true)
        .text("Distance (px)")
        .max_decimals(1)
        .clamping(egui::SliderClamping::Edits);
    if ui
        .add(slider)
        .on_hover_text("A prediction within this distance of its nearest annotated SEP finds it")
        .changed()
    {
        out.push(Action::Review(ReviewAction::Threshold(t)));
    }
    if let Some(g) = gsd {
        let mm = t * g;
        ui.label(RichText::new(format!("= {mm:.1} mm on the ground")).weak());
    }
    ui.horizontal(|ui| {
        let mut cut = app.review.min_score;
        let slider = egui::Slider::new(&mut cut, 0.0..=1.0)
            .text("Score cut-off")
            .max_decimals(3)
            .clamping(egui::SliderClamping::Edits);
        if ui
            .add(slider)
            .on_hover_text("Predictions scored below this are left out")
            .changed()
        {
            out.push(Action::Review(ReviewAction::CutOff(cut)));
        }
        command_button(out, ui, Command::BestCutOff);
    });
    let mut all_frames = app.review.all_frames;
    if ui
        .checkbox(&mut all_frames, "All frames")
        .on_hover_text("Also frames not marked done or reviewed (stemmark eval --all-frames)")
        .changed()
    {
        out.push(Action::Review(ReviewAction::AllFrames(all_frames)));
    }

    let Some(seq) = app.sequence_review() else {
        ui.label("No predictions for this sequence yet: run the model on it (Shift+R) or open a predictions folder");
        return;
    };
    let in_review = seq.frames.len();
    let mut coverage = format!("{in_review} of {} frames in the review", seq.n_frames);
    if seq.not_predicted > 0 {
        coverage.push_str(&format!("; {} without predictions", seq.not_predicted));
    }
    if seq.not_annotated > 0 {
        coverage.push_str(&format!("; {} not done", seq.not_annotated));
    }
    ui.label(coverage);
    if let Some(out) = app.review_outcomes() {
        let e = &out.evaluation;
        ui.horizontal_wrapped(|ui| {
            count(ui, "TP", e.tp, theme::REVIEW_TP);
            count(ui, "FP", e.fp, theme::REVIEW_FP);
            count(ui, "FN", e.fn_count, theme::REVIEW_FN);
            count(ui, "ignored", e.ignored, theme::REVIEW_IGNORED);
        });
        let kept = e.tp + e.fp;
        let precision = if kept > 0 {
            format!("{:.1} %", 100.0 * e.tp as f64 / kept as f64)
        } else {
            "–".to_owned()
        };
        let recall = if e.n_gt > 0 {
            format!("{:.1} %", 100.0 * e.tp as f64 / e.n_gt as f64)
        } else {
            "–".to_owned()
        };
        ui.label(format!("Precision {precision} · recall {recall}"));
        command_line_ui(app, ui);
    }
    if let Some(counts) = app.review_counts(app.current.1) {
        ui.label(format!(
            "This frame: {} TP, {} FP, {} FN",
            counts.tp, counts.fp, counts.fn_count
        ));
    } else {
        ui.label(RichText::new("This frame is not in the review").weak());
    }
    ui.horizontal_wrapped(|ui| {
        command_button(out, ui, Command::PreviousError);
        command_button(out, ui, Command::NextError);
        command_button(out, ui, Command::ToggleGallery);
    });
    ui.horizontal_wrapped(|ui| {
        command_button(out, ui, Command::AcceptPrediction);
        command_button(out, ui, Command::AcceptPredictionsOnFrame);
        command_button(out, ui, Command::PredictionsAsProposals);
    });
    comparison_ui(app, ui, out);
    ui.separator();
    let mut filter = app.review.filter;
    ui.horizontal(|ui| {
        let text = ui.label("Frame list");
        egui::ComboBox::from_id_salt("review_filter")
            .selected_text(filter.label())
            .show_ui(ui, |ui| {
                for f in [
                    ErrorFilter::All,
                    ErrorFilter::FalseNegatives,
                    ErrorFilter::FalsePositives,
                ] {
                    ui.selectable_value(&mut filter, f, f.label());
                }
            })
            .response
            .labelled_by(text.id);
    });
    if filter != app.review.filter {
        out.push(Action::Review(ReviewAction::Filter(filter)));
    }
    let list = app.review_frame_list();
    let names = frame_names(app);
    let seq = app.current.0;
    for (f, c) in list.iter().take(FRAMES_LISTED) {
        let name = names.get(*f).map_or("", String::as_str);
        let text = format!(
            "{} {name} · {} FN · {} FP · {} TP",
            f + 1,
            c.fn_count,
            c.fp,
            c.tp
        );
        if ui.selectable_label(app.current.1 == *f, text).clicked() {
            out.push(Action::GoTo { seq, frame: *f });
        }
    }
    if list.len() > FRAMES_LISTED {
        ui.label(format!("… and {} more", list.len() - FRAMES_LISTED));
    }
}

/// The `stemmark eval` command that gives these counts (its table's row for the sequence at the
/// panel's distance and cut-off), with a button that copies it.
fn command_line_ui(app: &Workbench, ui: &mut egui::Ui) {
    let Some(args) = app.review_eval_args() else {
        return;
    };
    let line = super::current::shell_line("stemmark", &args);
    ui.horizontal(|ui| {
        ui.label(RichText::new("Same counts on the command line:").weak());
        if ui
            .small_button("Copy")
            .on_hover_text("Copy the stemmark eval command (add --out FOLDER)")
            .clicked()
        {
            ui.ctx().copy_text(format!("{line} --out report"));
        }
    });
    ui.add(egui::Label::new(RichText::new(line).monospace().weak().small()).wrap());
}

/// The comparison with a second set: the errors each makes alone, on the sequence and on this
/// frame, and the frames where they differ most.
fn comparison_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let Some(c) = app.comparison() else {
        return;
    };
    ui.separator();
    ui.label(RichText::new(format!("A: {}", app.source_label(app.review.source))).strong());
    ui.label(RichText::new(format!("B: {}", app.source_label(c.source))).strong());
    if c.sequence.is_none() {
        ui.label("B has no predictions for the counted frames of this sequence");
        return;
    }
    let ((a_fn, a_fp), (b_fn, b_fp)) = c.totals();
    ui.label(format!(
        "On {} frames both predicted: only A: {a_fn} FN, {a_fp} FP · only B: {b_fn} FN, {b_fp} FP",
        c.frames.len()
    ));
    if let Some(d) = c.frames.get(&app.current.1) {
        let ((a_fn, a_fp), (b_fn, b_fp)) = (d.only_a(), d.only_b());
        ui.label(format!(
            "This frame: only A: {a_fn} FN, {a_fp} FP · only B: {b_fn} FN, {b_fp} FP"
        ));
    }
    // (frame, A's alone, B's alone), each as (false negatives, false positives).
    type Row = (usize, (usize, usize), (usize, usize));
    let list: Vec<Row> = c
        .frames_by_disagreement()
        .into_iter()
        .map(|(f, d)| (f, d.only_a(), d.only_b()))
        .collect();
    let names = frame_names(app);
    let seq = app.current.0;
    egui::CollapsingHeader::new(format!("Frames where A and B differ ({})", list.len()))
        .id_salt("review_compare_frames")
        .default_open(true)
        .show(ui, |ui| {
            for (f, a, b) in list.iter().take(FRAMES_LISTED) {
                let name = names.get(*f).map_or("", String::as_str);
                let text = format!(
                    "{} {name} · only A {} FN {} FP · only B {} FN {} FP",
                    f + 1,
                    a.0,
                    a.1,
                    b.0,
                    b.1
                );
                if ui.selectable_label(app.current.1 == *f, text).clicked() {
                    out.push(Action::GoTo { seq, frame: *f });
                }
            }
            if list.len() > FRAMES_LISTED {
                ui.label(format!("… and {} more", list.len() - FRAMES_LISTED));
            }
        });
}

/// The names of the frames of the sequence on screen.
fn frame_names(app: &Workbench) -> Vec<String> {
    app.document()
        .and_then(|d| d.dataset.sequences.get(app.current.0))
        .map(|s| s.frames.iter().map(|f| f.name.clone()).collect())
        .unwrap_or_default()
}

fn count(ui: &mut egui::Ui, name: &str, n: usize, color: egui::Color32) {
    ui.label(RichText::new(format!("{n} {name}")).color(color).strong());
}

/// Table I: AP and MAD per sequence at the table threshold, as `stemmark eval` reports them.
fn table_ui(app: &Workbench, ui: &mut egui::Ui) {
    let threshold = app
        .review
        .table
        .as_ref()
        .map_or_else(String::new, |t| t.threshold.clone());
    ui.label(RichText::new(format!("Table I at {threshold} (as stemmark eval)")).strong());
    match app.review_table() {
        None => {}
        Some(Err(e)) => {
            ui.label(RichText::new(e).color(theme::ERROR_TEXT));
        }
        Some(Ok([])) => {
            ui.label("No sequence has predictions for its done frames");
        }
        Some(Ok(rows)) => {
            let compared = app.comparison().and_then(|c| c.table());
            let b_rows: Option<&[super::TableRow]> = compared.and_then(Result::ok);
            if let Some(Err(e)) = compared {
                ui.label(RichText::new(format!("B: {e}")).color(theme::ERROR_TEXT));
            }
            let columns = if b_rows.is_some() { 7 } else { 5 };
            egui::Grid::new("review_table_grid")
                .striped(true)
                .num_columns(columns)
                .show(ui, |ui| {
                    let headers: &[&str] = if b_rows.is_some() {
                        &[
                            "Sequence", "Frames", "SEPs", "AP (A)", "MAD (A)", "AP (B)", "MAD (B)",
                        ]
                    } else {
                        &["Sequence", "Frames", "SEPs", "AP", "MAD"]
                    };
                    for h in headers {
                        ui.label(RichText::new(*h).strong());
                    }
                    ui.end_row();
                    for row in rows {
                        if row.sequence == crate::report::OVERALL {
                            ui.label(&row.sequence).on_hover_text(format!(
                                "{}: {}, as stemmark eval's overall row",
                                crate::report::OVERALL,
                                crate::report::OVERALL_MEANS
                            ));
                        } else {
                            ui.label(&row.sequence);
                        }
                        ui.label(row.n_frames.to_string());
                        ui.label(row.n_gt.to_string());
                        ui.label(format!("{:.3}", row.ap));
                        ui.label(mad_text(row));
                        if let Some(b_rows) = b_rows {
                            match b_rows.iter().find(|b| b.sequence == row.sequence) {
                                Some(b) => {
                                    ui.label(format!("{:.3}", b.ap)).on_hover_text(format!(
                                        "B: {} frames, {} SEPs",
                                        b.n_frames, b.n_gt
                                    ));
                                    ui.label(mad_text(b));
                                }
                                None => {
                                    ui.label("–").on_hover_text("B has no predictions here");
                                    ui.label("–");
                                }
                            }
                        }
                        ui.end_row();
                    }
                });
            let left_out = rows
                .iter()
                .find(|r| r.sequence == crate::report::OVERALL)
                .map_or(0, |r| r.n_not_predicted);
            if left_out > 0 {
                ui.label(
                    RichText::new(format!(
                        "{left_out} annotated frames without predictions left out"
                    ))
                    .weak(),
                );
            }
        }
    }
}

/// A row's MAD in mm where the dataset has a ground sampling distance, else in px.
fn mad_text(row: &super::TableRow) -> String {
    match (row.mad_mm, row.mad_px) {
        (Some(mm), _) => format!("{mm:.2} mm"),
        (None, Some(px)) => format!("{px:.1} px"),
        (None, None) => "–".to_owned(),
    }
}
