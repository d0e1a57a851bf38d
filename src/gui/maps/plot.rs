//! The plot of the maps, in metres with equal aspect: the landmarks of A (circles) and B
//! (diamonds) in two Okabe–Ito colours, matched pairs joined by a line, outliers drawn hollow and
//! larger, uncertain landmarks (left out of the comparison) as grey plus signs, the footprint of
//! the frame on screen as a polygon, and a legend. A click picks the nearest landmark within a
//! few screen points and opens the frame that saw it best.

use egui_plot::{
    Arrows, Corner, Legend, MarkerShape, Plot, PlotPoint, PlotPoints, PlotTransform, Points,
    Polygon,
};

use crate::landmarks::{Comparison, LandmarkMap};

use super::super::actions::Action;
use super::super::app::Workbench;
use super::super::theme;
use super::{MapAction, MapSlot};

/// How near a click must be to a landmark to pick it, in screen points.
const PICK_RADIUS_UI: f32 = 8.0;

/// The colour and marker shape of a map's landmarks.
fn style(slot: MapSlot) -> (egui::Color32, MarkerShape) {
    match slot {
        MapSlot::A => (theme::MAP_A, MarkerShape::Circle),
        MapSlot::B => (theme::MAP_B, MarkerShape::Diamond),
    }
}

/// The landmarks of one map, split as the comparison sees them.
struct Split {
    matched: Vec<[f64; 2]>,
    outliers: Vec<[f64; 2]>,
    uncertain: Vec<[f64; 2]>,
}

fn split(map: &LandmarkMap, comparison: Option<&Comparison>, slot: MapSlot) -> Split {
    let all = || map.landmarks.iter().map(|l| [l.x_m, l.y_m]).collect();
    let Some(c) = comparison else {
        return Split {
            matched: all(),
            outliers: Vec::new(),
            uncertain: Vec::new(),
        };
    };
    let (outliers, ignored) = match slot {
        MapSlot::A => (&c.outliers_a, &c.ignored_a),
        MapSlot::B => (&c.outliers_b, &c.ignored_b),
    };
    let matched = c
        .matches
        .iter()
        .map(|m| match slot {
            MapSlot::A => m.a_m,
            MapSlot::B => m.b_m,
        })
        .collect();
    Split {
        matched,
        outliers: outliers.iter().map(|u| u.at_m).collect(),
        uncertain: ignored.iter().map(|u| u.at_m).collect(),
    }
}

/// The landmark of either map nearest to `pos_in_ui`, within [`PICK_RADIUS_UI`].
fn pick(app: &Workbench, t: &PlotTransform, pos_in_ui: egui::Pos2) -> Option<(MapSlot, u64)> {
    let mut best: Option<(f32, MapSlot, u64)> = None;
    for slot in MapSlot::BOTH {
        let Some(map) = app.map_in(slot) else {
            continue;
        };
        for l in &map.landmarks {
            let d = t
                .position_from_point(&PlotPoint::new(l.x_m, l.y_m))
                .distance(pos_in_ui);
            if d <= PICK_RADIUS_UI && best.is_none_or(|(b, _, _)| d < b) {
                best = Some((d, slot, l.id));
            }
        }
    }
    best.map(|(_, slot, id)| (slot, id))
}

/// Draws the plot into the rest of `ui`; returns how it mapped metres to the screen.
pub(super) fn plot_ui(
    app: &Workbench,
    ui: &mut egui::Ui,
    out: &mut Vec<Action>,
) -> Option<egui_plot::PlotTransform> {
    let comparison = app.maps.current_comparison().and_then(|c| c.as_ref().ok());
    let mut layers: Vec<(MapSlot, String, Split)> = Vec::new();
    for slot in MapSlot::BOTH {
        if let Some(shown) = app.maps.slot(slot) {
            layers.push((
                slot,
                format!("{}: {}", slot.name(), shown.map.sequence),
                split(&shown.map, comparison, slot),
            ));
        }
    }
    let pairs: (Vec<[f64; 2]>, Vec<[f64; 2]>) = comparison
        .map(|c| c.matches.iter().map(|m| (m.a_m, m.b_m)).unzip())
        .unwrap_or_default();
    let footprint = app.footprint();
    let selected = app.maps.selected.and_then(|(slot, id)| {
        let l = app.map_in(slot)?.landmarks.iter().find(|l| l.id == id)?;
        Some([l.x_m, l.y_m])
    });
    let compared = comparison.is_some();
    let response = Plot::new("landmark_maps")
        .data_aspect(1.0)
        .x_axis_label("x (m)")
        .y_axis_label("y (m)")
        .legend(Legend::default().position(Corner::LeftTop))
        .show(ui, move |plot| {
            if let Some((corners, key)) = footprint {
                plot.polygon(
                    Polygon::new(
                        format!("Frame on screen ({key})"),
                        PlotPoints::from(corners.to_vec()),
                    )
                    .stroke(egui::Stroke::new(2.0, theme::MAP_FOOTPRINT))
                    .fill_color(theme::with_alpha(theme::MAP_FOOTPRINT, 40)),
                );
            }
            if !pairs.0.is_empty() {
                plot.arrows(
                    Arrows::new(
                        "Matched pairs",
                        PlotPoints::from(pairs.0),
                        PlotPoints::from(pairs.1),
                    )
                    .tip_length(0.0)
                    .color(theme::MAP_MATCH),
                );
            }
            for (slot, name, split) in layers {
                let (color, shape) = style(slot);
                let matched = if compared {
                    format!("{name}, matched")
                } else {
                    name.clone()
                };
                plot.points(
                    Points::new(matched, PlotPoints::from(split.matched))
                        .shape(shape)
                        .color(color)
                        .filled(true)
                        .radius(4.0),
                );
                if !split.outliers.is_empty() {
                    plot.points(
                        Points::new(
                            format!("{name}, outliers"),
                            PlotPoints::from(split.outliers),
                        )
                        .shape(shape)
                        .color(color)
                        .filled(false)
                        .radius(7.0),
                    );
                }
                if !split.uncertain.is_empty() {
                    plot.points(
                        Points::new(
                            format!("{name}, uncertain (not compared)"),
                            PlotPoints::from(split.uncertain),
                        )
                        .shape(MarkerShape::Plus)
                        .color(theme::MAP_UNCERTAIN)
                        .radius(5.0),
                    );
                }
            }
            if let Some(at) = selected {
                plot.points(
                    Points::new("Selected", PlotPoints::from(at))
                        .shape(MarkerShape::Circle)
                        .color(theme::MAP_HIGHLIGHT)
                        .filled(false)
                        .radius(11.0),
                );
            }
        });
    let t = response.transform;
    if response.response.clicked()
        && let Some(pos) = response.response.interact_pointer_pos()
        && let Some((slot, id)) = pick(app, &t, pos)
    {
        out.push(Action::Maps(MapAction::OpenLandmark { slot, id }));
    }
    Some(t)
}
