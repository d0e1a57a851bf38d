//! The panels of the window: menu and tool bar, dataset browser and frame list, the canvas, the
//! side panel (classes, view, overlay, model, selection, proposals), the status bar and the help
//! window.
//! Widgets only emit [`Command`]s or set view state; edits go through the app.

use egui::{Align2, Color32, FontId, Pos2, Rect, RichText, Sense, Shape, Stroke, Vec2};

use crate::annotate::FrameKey;
use crate::dataset::{FrameStatus, GeometryKind};
use crate::geometry::Point;

use super::app::{Level, Workbench};
use super::command::Command;
use super::document::Source;
use super::overlay::SIGMA_RANGE_PX;
use super::theme;
use super::tools::{ToolInput, ToolKind};
use super::view::{ViewMode, ndvi_color};

/// How long an information message stays on the canvas.
const INFO_MESSAGE_DURATION: std::time::Duration = std::time::Duration::from_secs(3);

/// Draws every panel.
pub fn ui(app: &mut Workbench, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| menu_ui(app, ui));
    egui::Panel::top("toolbar").show(ui, |ui| toolbar_ui(app, ui));
    egui::Panel::bottom("status").show(ui, |ui| status_ui(app, ui));
    egui::Panel::left("browser")
        .default_size(230.0)
        .show(ui, |ui| browser_ui(app, ui));
    egui::Panel::right("inspector")
        .default_size(260.0)
        .show(ui, |ui| side_ui(app, ui));
    egui::CentralPanel::default()
        .frame(egui::Frame::NONE.fill(theme::CANVAS_BACKGROUND))
        .show(ui, |ui| canvas_ui(app, ui));
    help_ui(app, ui);
    super::transfer::ui(app, ui);
}

/// A button for a command, with its tooltip and shortcut.
pub(super) fn command_button(app: &mut Workbench, ui: &mut egui::Ui, command: Command) {
    let mut tip = command.tooltip();
    if let Some(s) = command.shortcut() {
        tip = format!("{tip} ({})", ui.ctx().format_shortcut(&s));
    }
    if ui.button(command.label()).on_hover_text(tip).clicked() {
        app.queue(command);
    }
}

fn menu_item(app: &mut Workbench, ui: &mut egui::Ui, command: Command) {
    let shortcut = command
        .shortcut()
        .map(|s| ui.ctx().format_shortcut(&s))
        .unwrap_or_default();
    let button = egui::Button::new(command.label()).shortcut_text(shortcut);
    if ui.add(button).on_hover_text(command.tooltip()).clicked() {
        app.queue(command);
        ui.close();
    }
}

fn menu_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            menu_item(app, ui, Command::OpenDataset);
            menu_item(app, ui, Command::SaveAs);
            ui.separator();
            menu_item(app, ui, Command::Import);
            menu_item(app, ui, Command::Export);
            menu_item(app, ui, Command::ExportSplit);
        });
        ui.menu_button("Edit", |ui| {
            for c in [
                Command::Undo,
                Command::Redo,
                Command::DeleteSelection,
                Command::ToggleUncertain,
                Command::ToggleDragLock,
                Command::MarkDone,
                Command::CopyFromPrevious,
                Command::AcceptProposals,
                Command::DropProposals,
            ] {
                menu_item(app, ui, c);
            }
        });
        ui.menu_button("Go", |ui| {
            for c in [
                Command::NextFrame,
                Command::PreviousFrame,
                Command::FirstFrame,
                Command::LastFrame,
                Command::NextUnfinished,
            ] {
                menu_item(app, ui, c);
            }
        });
        ui.menu_button("View", |ui| {
            for c in [
                Command::ViewRgb,
                Command::ViewNir,
                Command::ViewNdvi,
                Command::ViewBlend,
                Command::ToggleOverlay,
                Command::ZoomFit,
                Command::ZoomOneToOne,
                Command::ZoomIn,
                Command::ZoomOut,
            ] {
                menu_item(app, ui, c);
            }
        });
        ui.menu_button("Model", |ui| {
            menu_item(app, ui, Command::RunModelOnFrame);
            menu_item(app, ui, Command::RunModelOnSequence);
            ui.separator();
            menu_item(app, ui, Command::LoadModel);
            menu_item(app, ui, Command::UseBuiltinModel);
            ui.separator();
            menu_item(app, ui, Command::TogglePredictions);
        });
        ui.menu_button("Help", |ui| menu_item(app, ui, Command::ShowHelp));
        ui.separator();
        ui.add(
            egui::TextEdit::singleline(&mut app.path_input)
                .hint_text("dataset folder")
                .desired_width(220.0),
        )
        .on_hover_text("Type a dataset folder and press Open (no file dialog needed)");
        if ui.button("Open").clicked() {
            app.queue(Command::OpenDataset);
        }
        ui.add(
            egui::TextEdit::singleline(&mut app.save_as_input)
                .hint_text("new folder for Save as…")
                .desired_width(160.0),
        );
    });
}

fn toolbar_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        for (command, kind) in [
            (Command::PointTool, ToolKind::Point),
            (Command::PolygonTool, ToolKind::Polygon),
            (Command::SelectTool, ToolKind::Select),
        ] {
            let tip = format!(
                "{} ({})",
                command.tooltip(),
                command
                    .shortcut()
                    .map(|s| ui.ctx().format_shortcut(&s))
                    .unwrap_or_default()
            );
            if ui
                .selectable_label(app.tool() == kind, command.label())
                .on_hover_text(tip)
                .clicked()
            {
                app.queue(command);
            }
        }
        ui.separator();
        command_button(app, ui, Command::Undo);
        command_button(app, ui, Command::Redo);
        ui.separator();
        command_button(app, ui, Command::PreviousFrame);
        command_button(app, ui, Command::NextFrame);
        ui.separator();
        command_button(app, ui, Command::ToggleUncertain);
        command_button(app, ui, Command::MarkDone);
        command_button(app, ui, Command::CopyFromPrevious);
        ui.separator();
        command_button(app, ui, Command::ZoomFit);
        command_button(app, ui, Command::ZoomOneToOne);
        command_button(app, ui, Command::ShowHelp);
    });
}

fn browser_ui(app: &mut Workbench, ui: &mut egui::Ui) {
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
            .add(egui::TextEdit::singleline(&mut app.goto_input).desired_width(50.0))
            .labelled_by(label.id);
        if response.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
            if let Ok(n) = app.goto_input.trim().parse::<usize>()
                && n >= 1
            {
                let seq = app.current.0;
                app.go_to(seq, n - 1);
            } else {
                app.canvas_error(format!(
                    "\"{}\" is not a frame number",
                    app.goto_input.trim()
                ));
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
                            let text = format!("{} {name} · {}", f + 1, status_name(*status));
                            if ui.selectable_label(current == (s, f), text).clicked() {
                                target = Some((s, f));
                            }
                        });
                    }
                });
        }
    });
    if let Some((s, f)) = target {
        app.go_to(s, f);
    }
}

/// A small filled circle in `color`, as a status or class mark.
fn color_dot(ui: &mut egui::Ui, color: Color32) {
    let (rect, _) = ui.allocate_exact_size(Vec2::splat(12.0), Sense::hover());
    ui.painter().circle_filled(rect.center(), 5.0, color);
}

/// A sequence of the browser: index, header, frames with their status.
type SequenceRow = (usize, String, Vec<(String, Option<FrameStatus>)>);

fn status_name(status: Option<FrameStatus>) -> &'static str {
    match status {
        None => "not loaded",
        Some(FrameStatus::Unlabelled) => "unlabelled",
        Some(FrameStatus::InProgress) => "in progress",
        Some(FrameStatus::Done) => "done",
        Some(FrameStatus::Reviewed) => "reviewed",
    }
}

fn side_ui(app: &mut Workbench, ui: &mut egui::Ui) {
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
                    theme::class_color(Some(c), i),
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
                    app.queue(Command::Class(n));
                }
            });
        }
        ui.checkbox(&mut app.tools.drag_lock, "Lock against drags")
            .on_hover_text(Command::ToggleDragLock.tooltip());
        ui.separator();

        ui.heading("View");
        ui.horizontal_wrapped(|ui| {
            for mode in ViewMode::ALL {
                ui.selectable_value(&mut app.mode, mode, mode.label());
            }
        });
        ui.add(egui::Slider::new(&mut app.adjust.brightness, -1.0..=1.0).text("Brightness"));
        ui.add(egui::Slider::new(&mut app.adjust.contrast, 0.1..=5.0).text("Contrast"));
        ui.add(egui::Slider::new(&mut app.adjust.gamma, 0.2..=5.0).text("Gamma"));
        if app.mode == ViewMode::Blend {
            ui.add(egui::Slider::new(&mut app.adjust.blend, 0.0..=1.0).text("NIR weight"));
        }
        if ui.button("Reset view adjustments").clicked() {
            app.adjust = super::view::Adjust::default();
        }
        ui.separator();

        ui.heading("Ground truth");
        ui.checkbox(&mut app.overlay.enabled, "Ground-truth overlay")
            .on_hover_text(Command::ToggleOverlay.tooltip());
        let sigma = ui
            .add(
                egui::Slider::new(&mut app.overlay.sigma_px, SIGMA_RANGE_PX)
                    .text("Sigma px")
                    .step_by(0.5),
            )
            .on_hover_text("σ of the likelihood, in pixels of the network's input");
        app.overlay.dragging = sigma.dragged();
        ui.add(egui::Slider::new(&mut app.overlay.opacity, 0.0..=1.0).text("Opacity"));
        if let Some(ms) = app.overlay.last_ms {
            ui.label(format!("Computed in {ms:.1} ms"));
        }
        ui.separator();

        super::predict::model_ui(app, ui);
        selection_ui(app, ui);
        proposals_ui(app, ui);
        conflicts_ui(app, ui);
        messages_ui(app, ui);
    });
}

fn selection_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let Some(ann) = app.current_annotation().cloned() else {
        return;
    };
    ui.heading("Plants");
    ui.label(format!(
        "{} plants, {} selected, {} uncertain",
        ann.plants.len(),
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
            app.apply_edit(&crate::annotate::Edit::SetUncertain {
                plant_ids: vec![plant.id],
                uncertain,
            });
        }
        let mut note = plant.note.clone().unwrap_or_default();
        let response = ui.add(egui::TextEdit::singleline(&mut note).hint_text("note"));
        if response.changed() {
            app.apply_edit(&crate::annotate::Edit::SetNote {
                plant_id: plant.id,
                note: Some(note),
            });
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
                app.tools.selection = std::collections::BTreeSet::from([p.id]);
            }
        }
    }
    ui.separator();
}

fn proposals_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let Some(proposals) = &app.proposals else {
        if app.proposal_job.is_some() {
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
        command_button(app, ui, Command::AcceptProposals);
        command_button(app, ui, Command::DropProposals);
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
        app.accept_proposals(Some(i));
    }
    ui.separator();
}

fn conflicts_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let conflicts = app
        .document()
        .map(|d| d.conflicts.clone())
        .unwrap_or_default();
    if conflicts.is_empty() {
        return;
    }
    ui.heading(RichText::new("Changed on disk").color(theme::ERROR_TEXT));
    for key in conflicts {
        ui.label(format!("{key} was changed by another program"));
        ui.horizontal(|ui| {
            if ui.button("Keep mine").clicked() {
                app.resolve_conflict(&key, true);
            }
            if ui.button("Reload from disk").clicked() {
                app.resolve_conflict(&key, false);
            }
        });
    }
    ui.separator();
}

fn messages_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    if app.messages().is_empty() {
        return;
    }
    ui.heading("Messages");
    for m in app.messages().iter().rev().take(8) {
        let color = theme::level_color(m.level);
        ui.label(RichText::new(&m.text).color(color));
    }
}

fn status_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        match app.pointer_in_image {
            Some(p) => {
                let mut text = format!("x {:.1} y {:.1} px", p.x, p.y);
                if let Some(gsd) = app.document().and_then(|d| d.dataset.meta.gsd_mm_per_px) {
                    text.push_str(&format!(" ({:.1}, {:.1} mm)", p.x * gsd, p.y * gsd));
                }
                ui.label(text);
                if let Some(t) = &app.texture
                    && let (Ok(col), Ok(row)) =
                        (u32::try_from(p.x as i64), u32::try_from(p.y as i64))
                    && col < t.image.width
                    && row < t.image.height
                {
                    let i = (row * t.image.width + col) as usize;
                    let rgb = t.image.rgb.get(i * 3..i * 3 + 3);
                    let nir = t.image.nir.get(i);
                    if let (Some([r, g, b]), Some(n)) = (rgb.map(|c| [c[0], c[1], c[2]]), nir) {
                        ui.label(format!("R {r} G {g} B {b} NIR {n}"));
                    }
                }
                if app.predictions_shown()
                    && let Some(v) = app
                        .prediction_of_current_frame()
                        .and_then(|prediction| prediction.likelihood_at(p))
                {
                    ui.label(format!("Predicted {v:.2}"))
                        .on_hover_text("The model's likelihood under the pointer");
                }
            }
            None => {
                ui.label("—");
            }
        }
        ui.separator();
        if let Some(t) = app.transform {
            let ppp = ui.ctx().pixels_per_point();
            ui.label(format!("Zoom {:.0} %", t.zoom * ppp * 100.0));
        }
        ui.separator();
        if let Some(ann) = app.current_annotation() {
            ui.label(format!("Frame {}", status_name(Some(ann.status))));
        }
        ui.separator();
        let saved = if app.document().is_some_and(|d| d.read_only.is_some()) {
            "Read-only".to_owned()
        } else if app.all_saved() {
            "All changes saved".to_owned()
        } else {
            "Saving…".to_owned()
        };
        ui.label(saved);
        if let Some(ms) = app.last_switch().and_then(|s| s.on_screen_ms) {
            ui.separator();
            ui.label(format!("Frame shown in {ms:.0} ms"));
        }
        let (bytes, frames) = app.cache_usage();
        ui.separator();
        ui.label(format!("Cache {frames} frames, {} MiB", bytes >> 20));
    });
}

fn help_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let mut open = app.help_open;
    egui::Window::new("Shortcuts")
        .open(&mut open)
        .collapsible(false)
        .default_width(420.0)
        .show(ui.ctx(), |ui| {
            egui::Grid::new("shortcuts").striped(true).show(ui, |ui| {
                for command in Command::all().into_iter().filter(|c| c.is_listed()) {
                    let mut keys = command
                        .shortcut()
                        .map(|s| ui.ctx().format_shortcut(&s))
                        .unwrap_or_default();
                    if command == Command::Redo
                        && let Some(alt) = Command::RedoAlt.shortcut()
                    {
                        keys = format!("{keys} or {}", ui.ctx().format_shortcut(&alt));
                    }
                    ui.label(keys);
                    ui.label(command.label());
                    ui.label(command.tooltip());
                    ui.end_row();
                }
                for (keys, what) in [
                    ("Enter", "Close the polygon being drawn"),
                    ("Backspace", "Remove the polygon's last vertex"),
                    ("Esc", "Cancel the polygon, or clear the selection"),
                    ("Mouse wheel", "Zoom about the cursor"),
                    ("Middle drag or Space + drag", "Pan"),
                    ("Shift + click", "Add to or remove from the selection"),
                ] {
                    ui.label(keys);
                    ui.label(what);
                    ui.label("");
                    ui.end_row();
                }
            });
        });
    app.help_open = open;
}

/// The canvas: image, overlay, plants, the tool's input, zoom and pan.
fn canvas_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let rect = ui.max_rect();
    let response = ui.allocate_rect(rect, Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    let Some(size) = app.current_annotation().map(|a| a.image) else {
        app.transform = None;
        let text = if app.is_opening() {
            "Opening…"
        } else {
            "No dataset open"
        };
        painter.text(
            rect.center(),
            Align2::CENTER_CENTER,
            text,
            FontId::proportional(20.0),
            theme::INFO_TEXT,
        );
        return;
    };
    let ppp = ui.ctx().pixels_per_point();
    let transform = app.view.transform(rect, size.width, size.height);

    // Zoom with the wheel about the cursor; pan with the middle button or Space + drag.
    let (scroll, zoom_delta, space) = ui.input(|i| {
        (
            i.smooth_scroll_delta.y,
            i.zoom_delta(),
            i.key_down(egui::Key::Space),
        )
    });
    if let Some(hover) = response.hover_pos() {
        let factor = (scroll / 200.0).exp() * zoom_delta;
        if (factor - 1.0).abs() > 1e-4 {
            app.view
                .zoom_about(factor, hover, &transform, (size.width, size.height), ppp);
        }
    }
    let panning = response.dragged_by(egui::PointerButton::Middle)
        || (space && response.dragged_by(egui::PointerButton::Primary));
    if panning {
        app.view.pan_by(response.drag_delta());
    }
    app.pan_grab = space;
    let transform = app.view.transform(rect, size.width, size.height);
    app.transform = Some(transform);

    // Image and overlay.
    let image_rect = transform.image_rect_in_ui(size.width, size.height);
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    let key = app.current_key();
    match &app.texture {
        Some(t) if Some(&t.key) == key.as_ref() => {
            painter.image(t.handle.id(), image_rect, uv, Color32::WHITE);
        }
        _ => {
            painter.text(
                rect.center(),
                Align2::CENTER_CENTER,
                "Loading…",
                FontId::proportional(20.0),
                theme::INFO_TEXT,
            );
        }
    }
    if app.overlay.enabled
        && let Some(tex) = &app.overlay.texture
        && app.overlay.shown.as_ref().map(|s| &s.0) == key.as_ref()
    {
        let alpha = (app.overlay.opacity.clamp(0.0, 1.0) * 255.0) as u8;
        painter.image(tex.id(), image_rect, uv, Color32::from_white_alpha(alpha));
    }
    super::predict::paint_overlay(app, &painter, &transform);
    if app.mode == ViewMode::Ndvi {
        ndvi_legend(&painter, rect);
    }

    // Tool input.
    let hover = response.hover_pos();
    app.pointer_in_image = hover.map(|p| transform.image_from_ui(p));
    let (pressed, down, released, keys) = ui.input(|i| {
        (
            i.pointer.primary_pressed(),
            i.pointer.primary_down(),
            i.pointer.primary_released(),
            (
                i.key_pressed(egui::Key::Enter),
                i.key_pressed(egui::Key::Backspace),
                i.key_pressed(egui::Key::Escape),
                i.modifiers.shift,
            ),
        )
    });
    let typing = ui.ctx().egui_wants_keyboard_input();
    let pointer_on_canvas = hover.is_some() && response.contains_pointer();
    if !panning && !space && (pointer_on_canvas || app.tools.is_dragging()) {
        let input = ToolInput {
            pointer: app.pointer_in_image,
            pressed: pressed && pointer_on_canvas,
            down,
            released,
            pick_radius_px: transform.image_len(8.0),
            enter: keys.0 && !typing,
            backspace: keys.1 && !typing,
            escape: keys.2 && !typing,
            delete: false,
            shift: keys.3,
        };
        let proposal_hit = pressed
            && pointer_on_canvas
            && app.tool() == ToolKind::Select
            && proposal_at(app, input.pointer, input.pick_radius_px);
        if !proposal_hit {
            let class = app
                .current_class()
                .map(|c| c.name.clone())
                .unwrap_or_default();
            let ann = app.current_annotation().cloned();
            let effects = app.tools.handle(&input, ann.as_ref(), &class);
            for effect in effects {
                app.apply_effect(effect);
            }
        }
    }

    paint_plants(app, &painter, &transform);
    super::predict::paint_seps(app, &painter, &transform);
    paint_canvas_message(app, &painter, rect);
}

/// With the select tool, a click on a proposal accepts it.
fn proposal_at(app: &mut Workbench, pointer: Option<Point>, radius: f64) -> bool {
    let (Some(p), Some(proposals)) = (pointer, &app.proposals) else {
        return false;
    };
    let hit = proposals
        .plants
        .iter()
        .position(|plant| plant.sep_point().distance(p) <= radius);
    if let Some(i) = hit {
        app.accept_proposals(Some(i));
        true
    } else {
        false
    }
}

fn paint_plants(app: &Workbench, painter: &egui::Painter, t: &super::canvas::Transform) {
    let Some(ann) = app.current_annotation() else {
        return;
    };
    let classes = app.classes();
    let color_of = |name: &str| {
        let i = classes.iter().position(|c| c.name == name).unwrap_or(0);
        theme::class_color(classes.get(i), i)
    };
    let outline = Stroke::new(1.5, theme::MARKER_OUTLINE);
    let clip = painter.clip_rect().expand(20.0);
    let show_vertices = app.tool() == ToolKind::Polygon;
    for plant in &ann.plants {
        let color = color_of(&plant.class);
        let selected = app.selection().contains(&plant.id);
        let sep = t.ui_from_image(plant.sep_point());
        if let Some(ring) = &plant.polygon {
            let pts: Vec<Pos2> = ring.iter().map(|&v| t.ui_from_image(v.into())).collect();
            let bounds = Rect::from_points(&pts);
            if !clip.intersects(bounds) {
                continue;
            }
            let stroke = Stroke::new(
                if selected { 2.5 } else { 1.5 },
                if selected { theme::SELECTION } else { color },
            );
            if plant.uncertain {
                let mut closed = pts.clone();
                closed.extend(pts.first());
                painter.extend(Shape::dashed_line(&closed, stroke, 6.0, 4.0));
            } else {
                painter.add(Shape::closed_line(pts.clone(), stroke));
            }
            // Vertex handles only where they do not crowd the outline (or on the selection).
            let roomy = bounds.width().max(bounds.height()) > 12.0 * pts.len() as f32;
            if (show_vertices && roomy) || selected {
                for p in &pts {
                    painter.rect_filled(Rect::from_center_size(*p, Vec2::splat(6.0)), 0.0, color);
                    painter.rect_stroke(
                        Rect::from_center_size(*p, Vec2::splat(6.0)),
                        0.0,
                        outline,
                        egui::StrokeKind::Outside,
                    );
                }
            }
        } else if !clip.contains(sep) {
            continue;
        }
        let radius = 5.0;
        if plant.uncertain {
            painter.circle_stroke(sep, radius + 2.0, Stroke::new(2.0, theme::UNCERTAIN));
            painter.circle_stroke(sep, radius - 1.0, Stroke::new(2.0, color));
            painter.text(
                sep + Vec2::new(8.0, -8.0),
                Align2::LEFT_BOTTOM,
                "?",
                FontId::proportional(14.0),
                theme::UNCERTAIN,
            );
        } else {
            painter.circle_filled(sep, radius, color);
            painter.circle_stroke(sep, radius, outline);
        }
        if plant.polygon.is_some() {
            // The SEP of a polygon: a cross, so it reads as derived.
            let d = Vec2::splat(4.0);
            painter.line_segment([sep - d, sep + d], Stroke::new(2.0, theme::MARKER_OUTLINE));
            painter.line_segment(
                [sep + Vec2::new(-4.0, 4.0), sep + Vec2::new(4.0, -4.0)],
                Stroke::new(2.0, theme::MARKER_OUTLINE),
            );
        }
        if selected {
            painter.circle_stroke(sep, radius + 4.0, Stroke::new(2.0, theme::SELECTION));
        }
    }
    // Proposals: hollow, dashed, in their own colour.
    if let Some(proposals) = &app.proposals {
        let stroke = Stroke::new(2.0, theme::PROPOSAL);
        for plant in &proposals.plants {
            let sep = t.ui_from_image(plant.sep_point());
            painter.circle_stroke(sep, 7.0, stroke);
            painter.line_segment(
                [sep - Vec2::new(4.0, 0.0), sep + Vec2::new(4.0, 0.0)],
                stroke,
            );
            painter.line_segment(
                [sep - Vec2::new(0.0, 4.0), sep + Vec2::new(0.0, 4.0)],
                stroke,
            );
            if let Some(ring) = &plant.polygon {
                let mut pts: Vec<Pos2> = ring.iter().map(|&v| t.ui_from_image(v.into())).collect();
                pts.extend(pts.first().copied());
                painter.extend(Shape::dashed_line(&pts, stroke, 5.0, 4.0));
            }
        }
    }
    // The polygon being drawn, with its live centroid.
    if !app.tools.drawing.is_empty() {
        let mut pts: Vec<Pos2> = app
            .tools
            .drawing
            .iter()
            .map(|&p| t.ui_from_image(p))
            .collect();
        let pointer = app.pointer_in_image;
        if let Some(p) = pointer {
            pts.push(t.ui_from_image(p));
        }
        painter.add(Shape::line(pts.clone(), Stroke::new(2.0, theme::DRAWING)));
        for p in pts.iter().take(app.tools.drawing.len()) {
            painter.circle_filled(*p, 3.5, theme::DRAWING);
        }
        if let Some(c) = app.tools.drawing_centroid(pointer) {
            let c = t.ui_from_image(c);
            painter.circle_stroke(c, 5.0, Stroke::new(2.0, theme::DRAWING));
        }
    }
    if let Some((a, b)) = app.tools.selection_box(app.pointer_in_image) {
        let r = Rect::from_two_pos(t.ui_from_image(a), t.ui_from_image(b));
        painter.rect_stroke(
            r,
            0.0,
            Stroke::new(1.5, theme::BOX_SELECT),
            egui::StrokeKind::Middle,
        );
    }
}

fn paint_canvas_message(app: &Workbench, painter: &egui::Painter, rect: Rect) {
    let Some(message) = &app.canvas_message else {
        return;
    };
    // Information fades after a few seconds; refusals and errors stay until the next edit.
    if message.level == Level::Info && message.at.elapsed() > INFO_MESSAGE_DURATION {
        return;
    }
    painter
        .ctx()
        .request_repaint_after(INFO_MESSAGE_DURATION.saturating_sub(message.at.elapsed()));
    let color = theme::level_color(message.level);
    let pos = rect.center_top() + Vec2::new(0.0, 16.0);
    let galley = painter.layout(
        message.text.clone(),
        FontId::proportional(16.0),
        color,
        rect.width() - 40.0,
    );
    let bg = Rect::from_center_size(
        pos + Vec2::new(0.0, galley.size().y / 2.0),
        galley.size() + Vec2::splat(12.0),
    );
    painter.rect_filled(bg, 4.0, theme::ERROR_BACKGROUND);
    painter.galley(bg.min + Vec2::splat(6.0), galley, color);
}

fn ndvi_legend(painter: &egui::Painter, rect: Rect) {
    colour_bar_legend(
        painter,
        rect,
        0.0,
        |t| ndvi_color(t * 2.0 - 1.0),
        &[(0.0, "-1"), (0.5, "0"), (1.0, "1")],
        "NDVI",
    );
}

/// A colour bar at the bottom right of `rect` (raised by `raise` points above another one):
/// `colour` maps a position t in [0, 1] along the bar to a colour, `ticks` are labels at
/// positions along it, `title` sits above it.
pub(crate) fn colour_bar_legend(
    painter: &egui::Painter,
    rect: Rect,
    raise: f32,
    colour: impl Fn(f32) -> [u8; 3],
    ticks: &[(f32, &str)],
    title: &str,
) {
    let bar = Rect::from_min_size(
        rect.right_bottom() - Vec2::new(230.0, 44.0 + raise),
        Vec2::new(200.0, 12.0),
    );
    painter.rect_filled(
        bar.expand2(Vec2::new(14.0, 20.0)),
        4.0,
        theme::LEGEND_BACKGROUND,
    );
    let steps = 64;
    for i in 0..steps {
        let t0 = i as f32 / steps as f32;
        let t1 = (i + 1) as f32 / steps as f32;
        let [r, g, b] = colour((t0 + t1) / 2.0);
        let cell = Rect::from_min_max(
            Pos2::new(bar.left() + t0 * bar.width(), bar.top()),
            Pos2::new(bar.left() + t1 * bar.width() + 0.5, bar.bottom()),
        );
        painter.rect_filled(cell, 0.0, theme::rgb(r, g, b));
    }
    for &(t, label) in ticks {
        painter.text(
            Pos2::new(bar.left() + t * bar.width(), bar.bottom() + 2.0),
            Align2::CENTER_TOP,
            label,
            FontId::proportional(12.0),
            theme::INFO_TEXT,
        );
    }
    painter.text(
        bar.center_top() - Vec2::new(0.0, 2.0),
        Align2::CENTER_BOTTOM,
        title,
        FontId::proportional(12.0),
        theme::INFO_TEXT,
    );
}
