//! The windows of the training subsystem: "Train on this dataset" (the settings, then the live
//! loss curve and the validation AP of each checkpoint) and "Models of this dataset". Each draws
//! from what it is given to read, edits only its own widgets and pushes [`Action`]s.

use egui_plot::{Corner, Legend, Line, MarkerShape, Plot, PlotPoints, Points};

use crate::training::{DatasetModel, Device, ModelCard, Progress, estimate_seconds};

use super::super::actions::{Action, JobKey, Jobs};
use super::super::app::Workbench;
use super::super::jobs::JobProgress;
use super::super::messages::Level;
use super::super::theme;
use super::super::transfer::{dialog_origin, outcome_ui};
use super::{Role, StartChoice, TrainAction, TrainDialog, TrainState};

/// Checkpoints listed under the plots (the latest).
const CHECKPOINTS_LISTED: usize = 8;

/// What the dialog reads of the workbench besides its own state.
struct DatasetView {
    /// Per sequence of the dialog: (finished frames, frames).
    counts: Vec<(usize, usize)>,
    /// How the start choice "the model in use" reads.
    in_use: String,
    cuda_hint: &'static str,
}

pub(in crate::gui) fn train_window(app: &mut Workbench, ui: &mut egui::Ui) {
    if !app.train.dialog.open {
        return;
    }
    let Some(doc) = &app.doc else {
        app.train.dialog.open = false;
        return;
    };
    let counts = app
        .train
        .dialog
        .roles
        .iter()
        .map(|(id, _)| {
            doc.dataset
                .sequences
                .iter()
                .position(|s| s.id() == id)
                .map_or((0, 0), |s| doc.progress(s))
        })
        .collect();
    let view = DatasetView {
        counts,
        in_use: app.model.loaded.as_ref().map_or_else(
            || "the model in use (built-in)".to_owned(),
            |m| {
                if m.builtin {
                    "the model in use (built-in)".to_owned()
                } else {
                    format!("the model in use ({})", short(&m.origin))
                }
            },
        ),
        cuda_hint: "needs an NVIDIA GPU and a CUDA build of torch in the training package's Python",
    };
    let mut open = true;
    let mut actions = Vec::new();
    egui::Window::new("Train on this dataset")
        .open(&mut open)
        .default_pos(dialog_origin(ui))
        .collapsible(false)
        .default_width(560.0)
        .show(ui.ctx(), |ui| {
            dialog_ui(ui, &mut app.train, &app.jobs, &view, &mut actions);
        });
    app.train.dialog.open = open;
    app.actions.extend(actions);
}

fn dialog_ui(
    ui: &mut egui::Ui,
    state: &mut TrainState,
    jobs: &Jobs,
    view: &DatasetView,
    actions: &mut Vec<Action>,
) {
    let busy = state.running.is_some();
    let stopping = jobs
        .progress(JobKey::Training)
        .is_some_and(JobProgress::is_cancelled);
    ui.add_enabled_ui(!busy, |ui| {
        settings_ui(ui, &mut state.dialog, &state.models, view);
    });
    ui.separator();
    ui.horizontal(|ui| {
        let trains = state.dialog.roles.iter().any(|(_, r)| *r == Role::Train);
        if ui
            .add_enabled(!busy && trains, egui::Button::new("Train"))
            .on_hover_text("Export the finished frames and run the training package")
            .on_disabled_hover_text("Choose a sequence to train on (one with finished frames)")
            .clicked()
        {
            actions.push(Action::Train(TrainAction::Start));
        }
        if busy {
            let label = if stopping { "Stopping…" } else { "Cancel" };
            if ui
                .add_enabled(!stopping, egui::Button::new(label))
                .on_hover_text("Stop at the next step; its checkpoint is kept for Resume")
                .clicked()
            {
                actions.push(Action::Train(TrainAction::Cancel));
            }
        } else if let Some(r) = &state.resumable {
            let name = r
                .out
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if ui
                .button(format!("Resume {name}"))
                .on_hover_text("Go on from the checkpoint where it stopped")
                .clicked()
            {
                actions.push(Action::Train(TrainAction::Resume));
            }
        }
    });
    if let Some(job) = &state.running {
        let p = job.progress();
        let elapsed = jobs.elapsed_secs(JobKey::Training).unwrap_or(0.0);
        progress_ui(ui, &p, elapsed);
        curves_ui(ui, &p);
    } else if let Some(card) = &state.last_card {
        card_ui(ui, card);
    }
    outcome_ui(ui, state.outcome.as_ref());
}

fn settings_ui(
    ui: &mut egui::Ui,
    d: &mut TrainDialog,
    models: &[DatasetModel],
    view: &DatasetView,
) {
    ui.label(
        "Done and reviewed frames teach the model; validation sequences score each checkpoint \
         and the best one is kept. Without a validation sequence, a fifth of the training frames \
         is held out, whole.",
    );
    egui::Grid::new("train_roles")
        .num_columns(5)
        .striped(true)
        .show(ui, |ui| {
            ui.strong("Sequence");
            ui.strong("Finished frames");
            ui.strong("Train");
            ui.strong("Validate");
            ui.strong("Not used");
            ui.end_row();
            for (i, (id, role)) in d.roles.iter_mut().enumerate() {
                let (finished, total) = view.counts.get(i).copied().unwrap_or_default();
                ui.label(id.as_str());
                ui.label(format!("{finished} of {total}"));
                ui.add_enabled_ui(finished > 0, |ui| {
                    ui.radio_value(role, Role::Train, "")
                        .on_disabled_hover_text("No frame of it is done or reviewed");
                });
                ui.add_enabled_ui(finished > 0, |ui| {
                    ui.radio_value(role, Role::Validate, "")
                        .on_disabled_hover_text("No frame of it is done or reviewed");
                });
                ui.radio_value(role, Role::Unused, "");
                ui.end_row();
            }
        });
    ui.add_space(4.0);
    egui::Grid::new("train_settings")
        .num_columns(2)
        .show(ui, |ui| {
            ui.label("Steps");
            ui.horizontal(|ui| {
                ui.add(
                    egui::DragValue::new(&mut d.steps)
                        .range(1..=100_000)
                        .speed(10),
                );
                let device = d.device.name();
                match estimate_seconds(models, d.steps, device) {
                    Some((secs, basis)) => {
                        ui.label(format!("about {}", human_duration(secs)))
                            .on_hover_text(basis);
                    }
                    None => {
                        ui.label("no estimate yet on this device");
                    }
                }
            });
            ui.end_row();
            ui.label("Device");
            ui.horizontal(|ui| {
                ui.radio_value(&mut d.device, Device::Cpu, "CPU");
                ui.radio_value(&mut d.device, Device::Cuda, "CUDA GPU")
                    .on_hover_text(view.cuda_hint);
            });
            ui.end_row();
            ui.label("Start from");
            egui::ComboBox::from_id_salt("train_start")
                .selected_text(match d.start {
                    StartChoice::InUse => view.in_use.clone(),
                    StartChoice::Builtin => "the built-in model".to_owned(),
                    StartChoice::Scratch => "fresh weights (from scratch)".to_owned(),
                })
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut d.start, StartChoice::InUse, view.in_use.as_str());
                    ui.selectable_value(&mut d.start, StartChoice::Builtin, "the built-in model");
                    ui.selectable_value(
                        &mut d.start,
                        StartChoice::Scratch,
                        "fresh weights (from scratch)",
                    );
                });
            ui.end_row();
            ui.label("Name");
            ui.add(egui::TextEdit::singleline(&mut d.name).desired_width(200.0))
                .on_hover_text("Its folder in the dataset's .stemmark/models/");
            ui.end_row();
            ui.label("Python");
            ui.add(
                egui::TextEdit::singleline(&mut d.python)
                    .hint_text("default: $STEMMARK_PYTHON, else ~/.venvs/stemmark-train")
                    .desired_width(320.0),
            )
            .on_hover_text(
                "The Python that has the training package (training/README.md says how to \
                 install it)",
            );
            ui.end_row();
        });
}

fn progress_ui(ui: &mut egui::Ui, p: &Progress, elapsed: f64) {
    let (fraction, text) = match p.phase.as_str() {
        "training" if p.total > 0 => {
            let mut text = format!("step {} of {}", p.done, p.total);
            if let Some(loss) = p.loss {
                text.push_str(&format!(" · loss {loss:.5}"));
            }
            if let Some(c) = p.checkpoints.last() {
                text.push_str(&format!(" · validation AP {:.3}", c.mean_ap));
            }
            (p.done as f32 / p.total as f32, text)
        }
        "exporting" => (0.0, format!("exporting {} frames", p.total)),
        "writing" => (1.0, "writing the model".to_owned()),
        _ => (0.0, "starting the training package".to_owned()),
    };
    ui.add(egui::ProgressBar::new(fraction).text(text));
    let left = (p.phase == "training" && p.done > 0 && p.total > p.done)
        .then(|| elapsed / p.done as f64 * (p.total - p.done) as f64);
    ui.label(match left {
        Some(left) => format!(
            "{} so far, about {} left",
            human_duration(elapsed),
            human_duration(left)
        ),
        None => format!("{} so far", human_duration(elapsed)),
    });
}

/// The running loss by step, and the validation AP of each checkpoint.
fn curves_ui(ui: &mut egui::Ui, p: &Progress) {
    ui.columns(2, |cols| {
        if let [left, right] = cols {
            Plot::new("train_loss")
                .height(150.0)
                .x_axis_label("step")
                .y_axis_label("loss")
                .include_x(0.0)
                .include_y(0.0)
                .allow_drag(false)
                .allow_zoom(false)
                .allow_scroll(false)
                .show(left, |plot| {
                    let points: Vec<[f64; 2]> =
                        p.losses.iter().map(|&(s, l)| [f64::from(s), l]).collect();
                    plot.line(
                        Line::new("running loss", PlotPoints::from(points))
                            .color(theme::REVIEW_COMPARED_CURVE),
                    );
                });
            Plot::new("train_val_ap")
                .height(150.0)
                .legend(Legend::default().position(Corner::RightBottom))
                .x_axis_label("step")
                .y_axis_label("validation AP")
                .include_x(0.0)
                .include_x(p.total as f64)
                .include_y(0.0)
                .include_y(1.0)
                .allow_drag(false)
                .allow_zoom(false)
                .allow_scroll(false)
                .show(right, |plot| {
                    let points: Vec<[f64; 2]> = p
                        .checkpoints
                        .iter()
                        .map(|c| [f64::from(c.step), c.mean_ap])
                        .collect();
                    plot.line(Line::new("validation AP", PlotPoints::from(points.clone())));
                    plot.points(
                        Points::new("validation AP", PlotPoints::from(points))
                            .shape(MarkerShape::Circle)
                            .radius(4.0)
                            .filled(true),
                    );
                });
        }
    });
    for c in p.checkpoints.iter().rev().take(CHECKPOINTS_LISTED) {
        let mad = c
            .mean_mad_mm()
            .map_or_else(String::new, |m| format!(", MAD {m:.2} mm"));
        ui.label(format!(
            "step {}: validation AP {:.3} at {}{mad}",
            c.step, c.mean_ap, c.threshold
        ));
    }
}

fn card_ui(ui: &mut egui::Ui, card: &ModelCard) {
    ui.label(format!(
        "{}: {} steps from {} on {} training frames, validated on {} frames ({}) in {}",
        card.name,
        card.steps,
        card.start,
        card.train.frames,
        card.validation.frames,
        card.validation_kind,
        human_duration(card.seconds)
    ));
    for c in &card.checkpoints {
        let kept = if Some(c.step) == card.chosen_step {
            " (kept)"
        } else {
            ""
        };
        ui.label(format!(
            "step {}: validation AP {:.3} at {}{kept}",
            c.step, c.mean_ap, c.threshold
        ));
    }
}

pub(in crate::gui) fn models_window(app: &mut Workbench, ui: &mut egui::Ui) {
    if !app.train.models_open {
        return;
    }
    let in_use = app
        .model
        .loaded
        .as_ref()
        .map(|m| (m.builtin, m.origin.clone()));
    let mut open = true;
    let mut actions = Vec::new();
    egui::Window::new("Models of this dataset")
        .open(&mut open)
        .default_pos(dialog_origin(ui) + egui::vec2(40.0, 40.0))
        .collapsible(false)
        .default_width(620.0)
        .show(ui.ctx(), |ui| {
            models_ui(ui, &app.train, in_use.as_ref(), &mut actions);
        });
    app.train.models_open = open;
    app.actions.extend(actions);
}

fn models_ui(
    ui: &mut egui::Ui,
    state: &TrainState,
    in_use: Option<&(bool, String)>,
    actions: &mut Vec<Action>,
) {
    let builtin_in_use = in_use.is_none_or(|(builtin, _)| *builtin);
    egui::Grid::new("dataset_models")
        .num_columns(5)
        .striped(true)
        .show(ui, |ui| {
            ui.strong("Model");
            ui.strong("Validation AP");
            ui.strong("Trained");
            ui.strong("Created");
            ui.label("");
            ui.end_row();
            ui.label("built-in");
            ui.label("–");
            ui.label("ships with stemmark");
            ui.label("");
            use_button(
                ui,
                builtin_in_use,
                Action::Train(TrainAction::UseBuiltin),
                actions,
            );
            ui.end_row();
            for m in &state.models {
                let onnx = m.onnx();
                let used = in_use.is_some_and(|(_, origin)| *origin == onnx.display().to_string());
                ui.label(m.name.as_str());
                match &m.card {
                    Ok(card) => {
                        ui.label(
                            card.validation_ap
                                .map_or_else(|| "–".to_owned(), |ap| format!("{ap:.3}")),
                        );
                        ui.label(format!(
                            "{} steps on {} frames, from {}",
                            card.steps, card.train.frames, card.start
                        ));
                        ui.label(card.created.as_str());
                    }
                    Err(e) => {
                        ui.colored_label(theme::ERROR_TEXT, "no card")
                            .on_hover_text(e);
                        ui.label("");
                        ui.label("");
                    }
                }
                use_button(
                    ui,
                    used,
                    Action::Train(TrainAction::UseModel(onnx)),
                    actions,
                );
                ui.end_row();
            }
        });
    if state.models.is_empty() {
        ui.label("No model trained on this dataset yet: Train on this dataset… in the Model menu");
    }
    if !state.unfinished.is_empty() {
        outcome_ui(
            ui,
            Some(&(
                Level::Warning,
                format!(
                    "Unfinished trainings: {} (Resume in Train on this dataset…, or stemmark \
                     train --resume)",
                    state.unfinished.join(", ")
                ),
            )),
        );
    }
    if ui.button("Refresh").clicked() {
        actions.push(Action::Train(TrainAction::Refresh));
    }
}

fn use_button(ui: &mut egui::Ui, in_use: bool, action: Action, actions: &mut Vec<Action>) {
    if in_use {
        ui.label("in use");
    } else if ui.button("Use").clicked() {
        actions.push(action);
    }
}

/// The last part of a path, for labels.
fn short(path: &str) -> String {
    let p = std::path::Path::new(path);
    let parent = p
        .parent()
        .and_then(|d| d.file_name())
        .map(|n| n.to_string_lossy().into_owned());
    let name = p
        .file_name()
        .map_or_else(|| path.to_owned(), |n| n.to_string_lossy().into_owned());
    match parent {
        Some(dir) => format!("{dir}/{name}"),
        None => name,
    }
}

/// `95 s`, `12 min`, `1 h 20 min`.
fn human_duration(secs: f64) -> String {
    let secs = secs.max(0.0);
    if secs < 90.0 {
        format!("{secs:.0} s")
    } else if secs < 5400.0 {
        format!("{:.0} min", secs / 60.0)
    } else {
        let minutes = (secs / 60.0).round() as u64;
        format!("{} h {} min", minutes / 60, minutes % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::{human_duration, short};

    #[test]
    fn durations_read_at_a_glance() {
        assert_eq!(human_duration(42.0), "42 s");
        assert_eq!(human_duration(525.0), "9 min");
        assert_eq!(human_duration(7300.0), "2 h 2 min");
    }

    #[test]
    fn a_model_is_named_by_its_folder() {
        assert_eq!(
            short("/d/.stemmark/models/m-1/model.onnx"),
            "m-1/model.onnx"
        );
    }
}
