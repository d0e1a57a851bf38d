//! The dataset browser: the opening progress, Go to frame, and every sequence with its frames and
//! their status.

use crate::annotate::FrameKey;

use super::super::actions::{Action, Setting};
use super::super::app::Workbench;
use super::super::opening::Source;
use super::super::theme;
use super::super::train::MARKED;
use super::{color_dot, status_name};

pub(super) fn browser_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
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
        if app.opening.is_none() {
            ui.label(
                "No dataset open: use Open dataset… (Ctrl+O), type a path above, or drop a folder \
                 here; or make one for your own images with New dataset in the File menu (Ctrl+N)",
            );
        }
        return;
    };
    if doc.dataset.sequences.is_empty() {
        ui.heading(doc.name());
        ui.label(
            "No sequences yet: add your camera's images with Add sequence in the File menu (Ctrl+Shift+N)",
        );
        return;
    }
    ui.heading(doc.name());
    ui.horizontal(|ui| {
        let label = ui.label("Go to frame");
        let mut goto = app.inputs.goto.clone();
        let response = ui
            .add(egui::TextEdit::singleline(&mut goto).desired_width(50.0))
            .labelled_by(label.id);
        if response.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
            if let Ok(n) = goto.trim().parse::<usize>()
                && n >= 1
            {
                let seq = app.current.0;
                out.push(Action::GoTo { seq, frame: n - 1 });
            } else {
                let text = format!("\"{}\" is not a frame number", goto.trim());
                out.push(Action::CanvasError(text));
            }
        }
        if goto != app.inputs.goto {
            out.push(Action::Set(Setting::GoToText(goto)));
        }
    });
    ui.separator();
    let Some(doc) = app.document() else { return };
    let mut target = None;
    let current = app.current;
    // Every sequence as a header (a click opens its first frame), then the frames of the one on
    // screen: only the rows in view are drawn, and the list follows the current frame.
    let sequences: Vec<(usize, String)> = doc
        .dataset
        .sequences
        .iter()
        .enumerate()
        .map(|(s, seq)| {
            let (done, total) = doc.progress(s);
            let weeks = seq
                .weeks()
                .map_or_else(String::new, |w| format!(" · week {w}"));
            (s, format!("{}{weeks} · {done}/{total} done", seq.id()))
        })
        .collect();
    let frames: Vec<(String, Option<crate::dataset::FrameStatus>)> = doc
        .dataset
        .sequences
        .get(current.0)
        .map(|seq| {
            seq.frames
                .iter()
                .map(|f| {
                    let status = doc.status(&FrameKey::new(seq.id(), &f.name));
                    (f.name.clone(), status)
                })
                .collect()
        })
        .unwrap_or_default();
    let suggestions = app.suggestions();
    egui::ScrollArea::vertical()
        .id_salt("sequences")
        .max_height(ui.available_height() * 0.3)
        .show(ui, |ui| {
            for (s, header) in sequences {
                if ui.selectable_label(s == current.0, header).clicked() && s != current.0 {
                    target = Some((s, 0));
                }
            }
        });
    ui.separator();
    let row_height = ui.spacing().interact_size.y;
    let mut list = egui::ScrollArea::vertical()
        .id_salt("frames")
        .auto_shrink([false, false]);
    // Scroll to the current frame when it changes (End, Go to frame, the keys), not every frame,
    // so that the list can still be scrolled by hand.
    let followed = egui::Id::unique("frame list follows");
    if ui.data(|d| d.get_temp::<(usize, usize)>(followed)) != Some(current) {
        ui.data_mut(|d| d.insert_temp(followed, current));
        let step = row_height + ui.spacing().item_spacing.y;
        let centre = (ui.available_height() - row_height) / 2.0;
        list = list.vertical_scroll_offset((current.1 as f32 * step - centre).max(0.0));
    }
    list.show_rows(ui, row_height, frames.len(), |ui, rows| {
        for f in rows {
            let Some((name, status)) = frames.get(f) else {
                continue;
            };
            ui.horizontal(|ui| {
                let color = status.map_or(theme::ERROR_TEXT, theme::status_color);
                color_dot(ui, color);
                let mut text = format!("{} {name} · {}", f + 1, status_name(*status));
                if let Some(c) = app.review_counts(f) {
                    text.push_str(&format!(" · {} FN {} FP", c.fn_count, c.fp));
                }
                let suggested = suggestions.get(&f);
                if let Some(s) = suggested {
                    text.push_str(&format!(" · {} unsure", s.unsure));
                    if s.rank < MARKED {
                        text = format!("» {text}");
                    }
                }
                let response = ui.selectable_label(current.1 == f, text);
                let response = match suggested {
                    Some(s) if s.rank < MARKED => response.on_hover_text(format!(
                        "To annotate next: the model is unsure of {} detections here (Shift+U \
                         goes to the first)",
                        s.unsure
                    )),
                    _ => response,
                };
                if response.clicked() {
                    target = Some((current.0, f));
                }
            });
        }
    });
    if let Some((seq, frame)) = target {
        out.push(Action::GoTo { seq, frame });
    }
}
