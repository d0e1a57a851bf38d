//! The dataset browser: the opening progress, Go to frame, and every sequence with its frames and
//! their status.

use crate::annotate::FrameKey;

use super::super::actions::Action;
use super::super::app::Workbench;
use super::super::opening::Source;
use super::super::theme;
use super::{SequenceRow, color_dot, status_name};

pub(super) fn browser_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    if let Some(opening) = &app.opening {
        ui.heading("Opening");
        match (&opening.source, opening.progress.fraction()) {
            (Source::Demo(_), Some(f)) => {
                ui.label("Generating the demo dataset (first run only)");
                ui.add(egui::ProgressBar::new(f).show_percentage());
            }
            _ => {
                ui.label("Loading annotations");
                ui.spinner();
            }
        }
        ui.separator();
    }
    let Some(doc) = app.document() else {
        ui.label(
            "No dataset open: use Open dataset… (Ctrl+O), type a path above, or drop a folder here",
        );
        return;
    };
    ui.heading(doc.name());
    ui.horizontal(|ui| {
        let label = ui.label("Go to frame");
        let response = ui
            .add(egui::TextEdit::singleline(&mut app.inputs.goto).desired_width(50.0))
            .labelled_by(label.id);
        if response.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
            if let Ok(n) = app.inputs.goto.trim().parse::<usize>()
                && n >= 1
            {
                let seq = app.current.0;
                app.actions.push(Action::GoTo { seq, frame: n - 1 });
            } else {
                let text = format!("\"{}\" is not a frame number", app.inputs.goto.trim());
                app.actions.push(Action::CanvasError(text));
            }
        }
    });
    ui.separator();
    let Some(doc) = app.document() else { return };
    let mut target = None;
    let current = app.current;
    let rows: Vec<SequenceRow> = doc
        .dataset
        .sequences
        .iter()
        .enumerate()
        .map(|(s, seq)| {
            let (done, total) = doc.progress(s);
            let weeks = seq
                .weeks()
                .map_or_else(String::new, |w| format!(" · week {w}"));
            let header = format!("{}{weeks} · {done}/{total} done", seq.id());
            let frames = seq
                .frames
                .iter()
                .map(|f| {
                    (
                        f.name.clone(),
                        doc.status(&FrameKey::new(seq.id(), &f.name)),
                    )
                })
                .collect();
            (s, header, frames)
        })
        .collect();
    egui::ScrollArea::vertical().show(ui, |ui| {
        for (s, header, frames) in rows {
            egui::CollapsingHeader::new(header)
                .id_salt(("sequence", s))
                .default_open(s == current.0)
                .show(ui, |ui| {
                    for (f, (name, status)) in frames.iter().enumerate() {
                        ui.horizontal(|ui| {
                            let color = status.map_or(theme::ERROR_TEXT, theme::status_color);
                            color_dot(ui, color);
                            let mut text = format!("{} {name} · {}", f + 1, status_name(*status));
                            if s == current.0
                                && let Some(c) = app.review_counts(f)
                            {
                                text.push_str(&format!(" · {} FN {} FP", c.fn_count, c.fp));
                            }
                            if ui.selectable_label(current == (s, f), text).clicked() {
                                target = Some((s, f));
                            }
                        });
                    }
                });
        }
    });
    if let Some((seq, frame)) = target {
        app.actions.push(Action::GoTo { seq, frame });
    }
}
