//! The panels of the window, one file each: the menu and tool bar ([`menu`]), the dataset browser
//! and frame list ([`browser`]), the side panel with classes, view, overlay, model, selection,
//! proposals, conflicts and messages ([`side`]), the canvas ([`canvas`]), and the status bar and
//! help window ([`status`]).
//! Panels read the state and push [`Action`]s; only their own widget state (text fields,
//! sliders, view settings) changes while they are drawn.

pub mod browser;
pub mod canvas;
pub mod menu;
pub mod side;
pub mod status;

use egui::{Align2, Color32, FontId, Pos2, Rect, Sense, Vec2};

use super::actions::Action;
use super::app::Workbench;
use super::command::Command;
use super::theme;
use crate::dataset::FrameStatus;

/// Draws every panel. The panels and the review's windows read the state and push what their
/// widgets ask for: they get `&Workbench` and the action sink, nothing they could change. The
/// canvas (its view and tools) and the dialogs with their forms still change their own state
/// while drawn.
pub fn ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let mut out = std::mem::take(&mut app.actions);
    read_only_panels(app, ui, &mut out);
    app.actions = out;
    egui::CentralPanel::default()
        .frame(egui::Frame::NONE.fill(theme::CANVAS_BACKGROUND))
        .show(ui, |ui| canvas::canvas_ui(app, ui));
    let mut out = std::mem::take(&mut app.actions);
    status::help_ui(app, ui, &mut out);
    super::review::gallery_window(app, ui, &mut out);
    super::maps::maps_window(app, ui, &mut out);
    app.actions = out;
    super::transfer::ui(app, ui);
    super::train::train_window(app, ui);
    super::train::models_window(app, ui);
    app.revealed();
}

/// The panels around the canvas, in the order egui lays them out.
fn read_only_panels(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    egui::Panel::top("menu").show(ui, |ui| menu::menu_ui(app, ui, out));
    egui::Panel::top("toolbar").show(ui, |ui| menu::toolbar_ui(app, ui, out));
    egui::Panel::bottom("status").show(ui, |ui| status::status_ui(app, ui));
    egui::Panel::left("browser")
        .default_size(230.0)
        .show(ui, |ui| browser::browser_ui(app, ui, out));
    egui::Panel::right("inspector")
        .default_size(260.0)
        .show(ui, |ui| side::side_ui(app, ui, out));
    super::review::review_panel(app, ui, out);
}

/// A button for a command, with its tooltip and shortcut: a click pushes the command into `out`.
pub(crate) fn command_button(out: &mut Vec<Action>, ui: &mut egui::Ui, command: Command) {
    let mut tip = command.tooltip();
    if let Some(keys) = command.shortcut_text(ui.ctx()) {
        tip = format!("{tip} ({keys})");
    }
    if ui.button(command.label()).on_hover_text(tip).clicked() {
        out.push(Action::Command(command));
    }
}

/// A checkbox for a toggling command: a click pushes the command.
pub(crate) fn toggle(
    ui: &mut egui::Ui,
    out: &mut Vec<Action>,
    on: bool,
    text: &str,
    command: Command,
) {
    let mut checked = on;
    if ui
        .checkbox(&mut checked, text)
        .on_hover_text(command.tooltip())
        .changed()
    {
        out.push(Action::Command(command));
    }
}

/// A small filled circle in `color`, as a status or class mark.
pub(super) fn color_dot(ui: &mut egui::Ui, color: Color32) {
    let (rect, _) = ui.allocate_exact_size(Vec2::splat(12.0), Sense::hover());
    ui.painter().circle_filled(rect.center(), 5.0, color);
}

pub(super) fn status_name(status: Option<FrameStatus>) -> &'static str {
    match status {
        None => "not loaded",
        Some(FrameStatus::Unlabelled) => "unlabelled",
        Some(FrameStatus::InProgress) => "in progress",
        Some(FrameStatus::Done) => "done",
        Some(FrameStatus::Reviewed) => "reviewed",
    }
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
