//! The map view's window: where maps A and B come from, the radii, the comparison's figures (those
//! of `stemmark compare-maps`' report), the landmark last clicked, and the plot.

use egui::RichText;

use crate::landmarks::Comparison;
use crate::landmarks::merge::MergeMethod;

use super::super::actions::Action;
use super::super::app::Workbench;
use super::super::command::Command;
use super::super::theme;
use super::super::transfer::dialog_origin;
use super::{BuildFrom, MapAction, MapSlot, PlotLayout};

/// Width of the figures column, in points.
const FIGURES_WIDTH: f32 = 270.0;

/// The map view, when it is open.
/// The map view's window: it reads the state and pushes what its widgets ask for into `out`.
pub(in crate::gui) fn maps_window(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    if !app.maps.open {
        return;
    }
    let mut open = true;
    let mut window = egui::Window::new("Landmark maps")
        .id(egui::Id::unique("landmark_maps_window"))
        .open(&mut open)
        .default_pos(dialog_origin(ui))
        .default_size([1000.0, 640.0])
        .vscroll(false);
    let last = app.maps.window;
    if let Some(pos) = app.step_aside(ui.ctx(), last, out) {
        window = window.current_pos(pos);
    }
    let mut plot = None;
    let shown = window.show(ui.ctx(), |ui| {
        for slot in MapSlot::BOTH {
            source_ui(app, ui, slot, out);
        }
        settings_ui(app, ui, out);
        ui.separator();
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                ui.set_width(FIGURES_WIDTH);
                egui::ScrollArea::vertical()
                    .id_salt("map_figures_scroll")
                    .show(ui, |ui| figures_ui(app, ui, out));
            });
            ui.separator();
            plot = ui.vertical(|ui| super::plot::plot_ui(app, ui, out)).inner;
        });
    });
    let window = shown.map(|s| s.response.rect);
    let plot = plot.map(PlotLayout);
    if window != app.maps.window || plot != app.maps.plot_layout() {
        out.push(Action::Maps(MapAction::Shown { window, plot }));
    }
    if !open {
        out.push(Action::Maps(MapAction::CloseWindow));
    }
}

/// Where the map of `slot` comes from: a typed or picked file, or the sequence on screen.
fn source_ui(app: &Workbench, ui: &mut egui::Ui, slot: MapSlot, out: &mut Vec<Action>) {
    let (open, role) = match slot {
        MapSlot::A => (Command::OpenMapA, "reference"),
        MapSlot::B => (Command::OpenMapB, "scored against A"),
    };
    ui.horizontal_wrapped(|ui| {
        ui.label(RichText::new(format!("Map {}", slot.name())).strong())
            .on_hover_text(format!("Map {} ({role})", slot.name()));
        if let Some(input) = app.maps.path_input.get(slot.index()) {
            let mut text = input.clone();
            let typed = ui
                .add(
                    egui::TextEdit::singleline(&mut text)
                        .hint_text("map.json, its folder, or a CSV")
                        .desired_width(260.0),
                )
                .on_hover_text(
                    "Type a map file and press Open, or leave it empty for a file dialog",
                )
                .changed();
            if typed {
                out.push(Action::Maps(MapAction::PathInput(slot, text)));
            }
        }
        let tip = format!(
            "{} ({})",
            open.tooltip(),
            open.shortcut_text(ui.ctx()).unwrap_or_default()
        );
        if ui.button(open.label()).on_hover_text(tip).clicked() {
            out.push(Action::Maps(MapAction::Open(slot)));
        }
        for (from, what) in [
            (BuildFrom::Annotations, "annotations"),
            (BuildFrom::Predictions, "predictions"),
        ] {
            let label = format!("Build {} from {what}", slot.name());
            let tip = match from {
                BuildFrom::Annotations => {
                    "Map the sequence on screen from its annotations in memory, as `stemmark \
                     landmarks --annotations` would"
                }
                BuildFrom::Predictions => {
                    "Map the sequence on screen from the predictions the review shows (the model \
                     in use or an opened predictions folder), as `stemmark landmarks --pred` would"
                }
            };
            if ui.button(label).on_hover_text(tip).clicked() {
                out.push(Action::Maps(MapAction::Build(slot, from)));
            }
        }
        if app.is_loading_map(slot) {
            ui.spinner();
        }
        match app.maps.slot(slot) {
            Some(shown) => {
                let n = super::super::messages::count(
                    shown.map.landmarks.len(),
                    "landmark",
                    "landmarks",
                );
                ui.label(format!("{}: {n}", shown.label));
                if ui
                    .small_button("Close")
                    .on_hover_text("Forget this map")
                    .clicked()
                {
                    out.push(Action::Maps(MapAction::Close(slot)));
                }
            }
            None => {
                ui.weak("none");
            }
        }
    });
}

fn settings_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let mut s = app.maps.settings();
    ui.horizontal_wrapped(|ui| {
        let label = ui.label("Match radius (mm)");
        ui.add(egui::Slider::new(&mut s.match_radius_mm, 1.0..=200.0).step_by(0.5))
            .labelled_by(label.id)
            .on_hover_text(
                "Landmarks of A and B at most this far apart may match (the paper's 70 mm)",
            );
        ui.separator();
        ui.label("Merge");
        egui::ComboBox::from_id_salt("map merge")
            .selected_text(s.merge.name())
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut s.merge, MergeMethod::Gated, "gated")
                    .on_hover_text(
                        "A Mahalanobis gate on the poses' covariances (or the 7.9 mm GNSS error \
                         where poses.csv has none); at most one SEP of a frame per plant",
                    );
                ui.selectable_value(&mut s.merge, MergeMethod::Paper, "paper")
                    .on_hover_text("The paper's: SEPs within the merge radius, chained");
            })
            .response
            .on_hover_text("For maps built here: how SEPs of different frames become one plant");
        if s.merge == MergeMethod::Paper {
            let label = ui.label("Merge radius (mm)");
            ui.add(
                egui::DragValue::new(&mut s.merge_radius_mm)
                    .range(0.0..=100.0)
                    .speed(0.1),
            )
            .labelled_by(label.id)
            .on_hover_text(
                "For maps built here: SEPs of different frames closer than this are one plant",
            );
        }
        let model_cut_off = app.review_cut_off();
        let label = match &model_cut_off {
            Some(c) => format!("Model's cut-off ({:.3})", c.score),
            None => "Model's cut-off (none)".to_owned(),
        };
        ui.checkbox(&mut s.use_model_cut_off, label)
            .on_hover_text(match &model_cut_off {
                Some(c) => format!(
                    "For maps built from predictions: leave out detections scored below the \
                     model's cut-off, from {} (its best F1 on validation)",
                    c.from
                ),
                None => "For maps built from predictions: the model behind them has no card \
                         with a cut-off, so every detection is mapped; untick to set one"
                    .to_owned(),
            });
        if !s.use_model_cut_off {
            let label = ui.label("Min score");
            ui.add(
                egui::DragValue::new(&mut s.min_score)
                    .range(0.0..=1.0)
                    .speed(0.01),
            )
            .labelled_by(label.id)
            .on_hover_text(
                "For maps built from predictions: detections scored below this are left out",
            );
        }
    });
    if s != app.maps.settings() {
        out.push(Action::Maps(MapAction::Settings(s)));
    }
}

/// One row of the figures grid.
fn row(ui: &mut egui::Ui, name: &str, value: String) {
    ui.label(name);
    ui.label(value);
    ui.end_row();
}

fn figures_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    ui.heading("Comparison");
    match app.map_comparison() {
        Some(Ok(c)) => {
            let c: Comparison = c.clone();
            egui::Grid::new("map_figures")
                .num_columns(2)
                .striped(true)
                .show(ui, |ui| figures_grid(ui, &c));
        }
        Some(Err(e)) => {
            ui.colored_label(theme::ERROR_TEXT, e.to_owned());
        }
        None if app.map_in(MapSlot::A).is_some() && app.map_in(MapSlot::B).is_some() => {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("comparing…");
            });
        }
        None => {
            ui.weak("Open or build maps A and B to compare them");
        }
    }
    if let Some(problem) = app.footprint_problem() {
        ui.separator();
        ui.colored_label(theme::WARNING_TEXT, problem);
    }
    selected_ui(app, ui, out);
}

/// The figures of `compare-maps`' report: counts, recall, precision, errors in mm.
fn figures_grid(ui: &mut egui::Ui, c: &Comparison) {
    let e = &c.errors;
    row(
        ui,
        "Match radius",
        format!("{:.1} mm", c.match_radius_m * 1e3),
    );
    row(ui, "Landmarks A", c.a.landmarks.to_string());
    row(ui, "Landmarks B", c.b.landmarks.to_string());
    row(ui, "Matches", c.matches.len().to_string());
    row(ui, "Recall", format!("{:.1} %", 100.0 * c.recall));
    row(ui, "Precision", format!("{:.1} %", 100.0 * c.precision));
    row(ui, "Outliers A", c.outliers_a.len().to_string());
    row(ui, "Outliers B", c.outliers_b.len().to_string());
    row(
        ui,
        "Uncertain (left out)",
        format!("{} + {}", c.ignored_a.len(), c.ignored_b.len()),
    );
    row(ui, "Error mean", format!("{:.2} mm", e.distance_mm.mean));
    row(
        ui,
        "Error x",
        format!("{:.2} ± {:.2} mm", e.x_mm.mean, e.x_mm.std),
    );
    row(
        ui,
        "Error y",
        format!("{:.2} ± {:.2} mm", e.y_mm.mean, e.y_mm.std),
    );
    row(ui, "Error median", format!("{:.2} mm", e.median_mm));
    row(ui, "Error 95 %", format!("{:.2} mm", e.p95_mm));
}

/// The landmark last clicked, with a button that opens it again.
fn selected_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let Some((slot, id)) = app.maps.selected else {
        ui.separator();
        ui.weak("Click a landmark to open the frame that saw it best");
        return;
    };
    let Some(l) = app
        .map_in(slot)
        .and_then(|m| m.landmarks.iter().find(|l| l.id == id))
    else {
        return;
    };
    ui.separator();
    ui.label(RichText::new(format!("Landmark {id} of map {}", slot.name())).strong());
    ui.label(format!("at ({:.3}, {:.3}) m", l.x_m, l.y_m));
    if let Some(class) = &l.class {
        ui.label(format!(
            "class {class}{}",
            if l.uncertain { ", uncertain" } else { "" }
        ));
    }
    ui.label(format!(
        "seen in {} of {} frames",
        l.frames_seen, l.frames_visible
    ));
    if let Some(score) = l.mean_score {
        ui.label(format!("mean score {score:.3}"));
    }
    if ui
        .button("Open its best frame")
        .on_hover_text("The frame whose SEP of it is nearest to the image centre, zoomed on it")
        .clicked()
    {
        out.push(Action::Maps(MapAction::OpenLandmark { slot, id }));
    }
}
