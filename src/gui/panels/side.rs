//! The side panel: classes, view adjustments, the ground-truth overlay, the model, the selected
//! plants, proposals, conflicts with files changed on disk, and the messages.

use egui::{Color32, RichText};

use crate::annotate::{Edit, Resolution};
use crate::dataset::GeometryKind;

use super::super::actions::{Action, JobKey, Setting};
use super::super::app::Workbench;
use super::super::command::Command;
use super::super::messages::count;
use super::super::overlay::SIGMA_RANGE_PX;
use super::super::theme;
use super::super::tools::ToolEffect;
use super::super::view::ViewMode;
use super::command_button;
use super::{color_dot, toggle};

pub(super) fn side_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    egui::ScrollArea::vertical().show(ui, |ui| {
        ui.heading("Classes");
        let classes: Vec<(usize, String, GeometryKind, Color32)> = app
            .classes()
            .iter()
            .enumerate()
            .map(|(i, c)| {
                (
                    i,
                    c.name.clone(),
                    c.geometry,
                    theme::class_color_in(Some(c), i, app.markers.safe_palette),
                )
            })
            .collect();
        for (i, name, geometry, color) in classes {
            ui.horizontal(|ui| {
                color_dot(ui, color);
                let kind = match geometry {
                    GeometryKind::Point => "point",
                    GeometryKind::Polygon => "polygon",
                };
                let label = format!("{} {name} ({kind})", i + 1);
                if ui.selectable_label(app.class_index == i, label).clicked()
                    && let Ok(n) = u8::try_from(i + 1)
                {
                    out.push(Action::Command(Command::Class(n)));
                }
            });
        }
        toggle(
            ui,
            out,
            app.tools.drag_lock,
            "Lock against drags",
            Command::ToggleDragLock,
        );
        ui.separator();

        ui.heading("View");
        ui.horizontal_wrapped(|ui| {
            for mode in ViewMode::ALL {
                let command = Command::View(mode);
                let button = ui
                    .selectable_label(app.mode == mode, mode.label())
                    .on_hover_text(command.tooltip());
                if button.clicked() {
                    out.push(Action::Command(command));
                }
            }
        });
        let mut adjust = app.adjust;
        ui.add(egui::Slider::new(&mut adjust.brightness, -1.0..=1.0).text("Brightness"));
        ui.add(egui::Slider::new(&mut adjust.contrast, 0.1..=5.0).text("Contrast"));
        ui.add(egui::Slider::new(&mut adjust.gamma, 0.2..=5.0).text("Gamma"));
        if app.mode == ViewMode::Blend {
            ui.add(egui::Slider::new(&mut adjust.blend, 0.0..=1.0).text("NIR weight"));
        }
        if ui.button("Reset view adjustments").clicked() {
            adjust = super::super::view::Adjust::default();
        }
        if adjust != app.adjust {
            out.push(Action::Set(Setting::Adjust(adjust)));
        }
        let mut markers = app.markers;
        ui.add(
            egui::Slider::new(
                &mut markers.radius_ui,
                super::super::view::MarkerStyle::RADIUS_RANGE_UI,
            )
            .text("Marker size"),
        );
        ui.checkbox(&mut markers.safe_palette, "Colour-blind-safe colours")
            .on_hover_text(
                "Class colours that read with every common colour-vision deficiency and apart \
                 from leaves (off: the dataset's own colours)",
            );
        if markers != app.markers {
            out.push(Action::Set(Setting::Markers(markers)));
        }
        ui.separator();

        ui.heading("Ground truth");
        toggle(
            ui,
            out,
            app.overlay.enabled,
            "Ground-truth overlay",
            Command::ToggleOverlay,
        );
        let (mut sigma_px, mut opacity) = (app.overlay.sigma_px, app.overlay.opacity);
        let sigma = ui
            .add(
                egui::Slider::new(&mut sigma_px, SIGMA_RANGE_PX)
                    .text("Sigma px")
                    .step_by(0.5),
            )
            .on_hover_text("σ of the likelihood, in pixels of the network's input");
        let dragging = sigma.dragged();
        ui.add(egui::Slider::new(&mut opacity, 0.0..=1.0).text("Opacity"));
        let o = &app.overlay;
        if (sigma_px, opacity, dragging) != (o.sigma_px, o.opacity, o.dragging) {
            out.push(Action::Set(Setting::Overlay {
                sigma_px,
                opacity,
                dragging,
            }));
        }
        if let Some(ms) = app.overlay.last_ms {
            ui.label(format!("Computed in {ms:.1} ms"));
        }
        ui.separator();

        super::super::predict::model_ui(app, ui, out);
        selection_ui(app, ui, out);
        proposals_ui(app, ui, out);
        conflicts_ui(app, ui, out);
        messages_ui(app, ui);
    });
}

fn selection_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let Some(ann) = app.current_annotation().cloned() else {
        return;
    };
    ui.heading("Plants");
    ui.label(format!(
        "{}, {} selected, {} uncertain",
        count(ann.plants.len(), "plant", "plants"),
        app.selection().len(),
        ann.plants.iter().filter(|p| p.uncertain).count()
    ));
    let selected: Vec<_> = ann
        .plants
        .iter()
        .filter(|p| app.selection().contains(&p.id))
        .cloned()
        .collect();
    if let [plant] = selected.as_slice() {
        ui.label(format!(
            "Plant {} · {} · SEP ({:.1}, {:.1})",
            plant.id, plant.class, plant.sep[0], plant.sep[1]
        ));
        let mut uncertain = plant.uncertain;
        if ui.checkbox(&mut uncertain, "Uncertain").changed() {
            out.push(Action::Edit(Edit::SetUncertain {
                plant_ids: vec![plant.id],
                uncertain,
            }));
        }
        // Typing a note is one undo step: an interaction from focus to the loss of it.
        let mut note = plant.note.clone().unwrap_or_default();
        let response = ui
            .horizontal(|ui| {
                let label = ui.label("Note");
                ui.add(egui::TextEdit::singleline(&mut note).hint_text("note"))
                    .labelled_by(label.id)
            })
            .inner;
        if response.gained_focus() {
            out.push(Action::Tool(ToolEffect::BeginInteraction));
        }
        if response.changed() {
            out.push(Action::Edit(Edit::SetNote {
                plant_id: plant.id,
                note: Some(note),
            }));
        }
        if response.lost_focus() {
            out.push(Action::Tool(ToolEffect::EndInteraction));
        }
    }
    let uncertain: Vec<_> = ann.plants.iter().filter(|p| p.uncertain).collect();
    if !uncertain.is_empty() {
        ui.label("Uncertain plants");
        for p in uncertain {
            let text = format!("? {} {} ({:.0}, {:.0})", p.id, p.class, p.sep[0], p.sep[1]);
            if ui
                .selectable_label(app.selection().contains(&p.id), text)
                .clicked()
            {
                let only = std::collections::BTreeSet::from([p.id]);
                out.push(Action::Tool(ToolEffect::Select(only)));
            }
        }
    }
    ui.separator();
}

fn proposals_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let Some(proposals) = &app.proposals else {
        if app.is_running(JobKey::Proposals) {
            ui.label("Estimating the shift from the previous frame…");
        }
        return;
    };
    ui.heading("Proposals");
    let list: Vec<String> = proposals
        .plants
        .iter()
        .map(|p| format!("{} ({:.0}, {:.0})", p.class, p.sep[0], p.sep[1]))
        .collect();
    ui.horizontal(|ui| {
        command_button(out, ui, Command::AcceptProposals);
        command_button(out, ui, Command::DropProposals);
    });
    let mut accept = None;
    for (i, text) in list.iter().enumerate() {
        ui.horizontal(|ui| {
            ui.label(RichText::new(text).color(theme::PROPOSAL));
            if ui.small_button("Accept").clicked() {
                accept = Some(i);
            }
        });
    }
    if let Some(i) = accept {
        out.push(Action::AcceptProposal(Some(i)));
    }
    ui.separator();
}

fn conflicts_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let conflicts = app
        .document()
        .map(|d| d.conflicts().to_vec())
        .unwrap_or_default();
    if conflicts.is_empty() {
        return;
    }
    ui.heading(RichText::new("Changed on disk").color(theme::ERROR_TEXT));
    // One resolution at a time: the file of the one chosen is being read.
    let reading = app.is_running(JobKey::ConflictRead);
    for key in conflicts {
        ui.label(format!("{key} was changed by another program"));
        ui.add_enabled_ui(!reading, |ui| {
            ui.horizontal(|ui| {
                for (label, resolution, tooltip) in [
                    (
                        "Keep mine",
                        Resolution::KeepMine,
                        "Write the version on screen over the file",
                    ),
                    (
                        "Reload from disk",
                        Resolution::Reload,
                        "Show the file's version; this frame's edits and undo history go",
                    ),
                    (
                        "Keep both",
                        Resolution::KeepBoth,
                        "Add the file's plants to yours (plants within 1 px of each other are one)",
                    ),
                ] {
                    if ui.button(label).on_hover_text(tooltip).clicked() {
                        out.push(Action::ResolveConflict {
                            key: key.clone(),
                            resolution,
                        });
                    }
                }
            })
        });
    }
    ui.separator();
}

fn messages_ui(app: &Workbench, ui: &mut egui::Ui) {
    if app.messages().is_empty() {
        return;
    }
    ui.heading("Messages");
    for m in app.messages().iter().rev().take(8) {
        let color = theme::level_color(m.level);
        ui.label(RichText::new(&m.text).color(color));
    }
}
