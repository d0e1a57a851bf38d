//! The PR curves of review mode's panel: A's curve at each distance, B's at the chosen one, the
//! mark where the score cut-off stops on each, and a legend of their own beside the plot (below
//! it where the panel is narrow) so that no curve hides under it.

use egui::RichText;
use egui_plot::{Line, LineStyle, MarkerShape, Plot, PlotPoints, Points};

use super::super::actions::Action;
use super::super::app::Workbench;
use super::super::theme;
use super::{Outcomes, ReviewAction};
use crate::evaluation::PrPoint;

/// Points of a curve drawn at most (a curve has one point per prediction).
const CURVE_POINTS_DRAWN: usize = 2000;

/// The narrowest PR plot drawn with its legend beside it; with less room the legend goes below.
const PLOT_MIN_WIDTH: f32 = 200.0;
/// The legend's stroke sample.
const LEGEND_SAMPLE: egui::Vec2 = egui::vec2(28.0, 12.0);

/// What the accessibility tree (and the tests) call the PR plot.
pub const PR_PLOT_LABEL: &str = "Precision-recall curves";

/// One curve of the PR plot, as the plot draws it and the legend names it.
struct CurveStyle<'a> {
    name: String,
    curve: &'a [PrPoint],
    color: egui::Color32,
    width: f32,
    line: LineStyle,
    mark: MarkerShape,
    dashed: bool,
}

/// The PR curves of the sequence, with their legend beside the plot (below it where the panel is
/// narrow) so that no curve hides under it; a click on the chosen threshold's curve sets the
/// cut-off.
pub(super) fn curves_ui(app: &Workbench, ui: &mut egui::Ui, actions: &mut Vec<Action>) {
    let Some(out) = app.review_outcomes() else {
        ui.label("No curves: nothing to review in this sequence");
        return;
    };
    let chosen = app.review.threshold_px;
    let min_score = app.review.min_score;
    // With a comparison, A's curves are named A and B's curve at the chosen distance is added.
    let compared = app
        .comparison()
        .and_then(|c| c.outcomes.as_ref())
        .and_then(|o| o.curves.iter().find(|c| c.threshold_px == chosen));
    let prefix = if app.comparison().is_some() {
        "A: "
    } else {
        ""
    };
    let mut styles: Vec<CurveStyle<'_>> = out
        .curves
        .iter()
        .enumerate()
        .map(|(i, c)| CurveStyle {
            name: format!("{prefix}{} · AP {:.3}", c.label, c.evaluation.ap),
            curve: &c.evaluation.curve,
            color: theme::PR_CURVES[i % theme::PR_CURVES.len()],
            width: if c.threshold_px == chosen { 3.0 } else { 1.5 },
            line: LineStyle::Solid,
            mark: MarkerShape::Circle,
            dashed: false,
        })
        .collect();
    if let Some(c) = compared {
        // B at the chosen distance: dashed, vermilion, square cut-off mark.
        styles.push(CurveStyle {
            name: format!("B: {} · AP {:.3}", c.label, c.evaluation.ap),
            curve: &c.evaluation.curve,
            color: theme::REVIEW_COMPARED_CURVE,
            width: 3.0,
            line: LineStyle::dashed_loose(),
            mark: MarkerShape::Square,
            dashed: true,
        });
    }
    let legend_width = legend_width(ui, &styles);
    let beside = ui.available_width() >= PLOT_MIN_WIDTH + legend_width;
    let plot = |ui: &mut egui::Ui, width: f32, height: f32| {
        let shown = Plot::new("review_pr")
            .width(width)
            .height(height)
            .x_axis_label("Recall")
            .y_axis_label("Precision")
            .include_x(0.0)
            .include_x(1.0)
            .include_y(0.0)
            .include_y(1.0)
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .show(ui, |plot| {
                for style in &styles {
                    draw_curve(plot, style, min_score);
                }
                plot.pointer_coordinate()
            });
        shown
            .response
            .widget_info(|| egui::WidgetInfo::labeled(egui::Role::Figure, true, PR_PLOT_LABEL));
        shown
    };
    let shown = if beside {
        let height = ui.available_height();
        let width = ui.available_width() - legend_width;
        ui.horizontal_top(|ui| {
            let shown = plot(ui, width, height);
            ui.vertical(|ui| legend_ui(ui, &styles));
            shown
        })
        .inner
    } else {
        let rows = styles.len() as f32 * (ui.spacing().interact_size.y + 2.0);
        let height = (ui.available_height() - rows).max(80.0);
        let shown = plot(ui, ui.available_width(), height);
        ui.horizontal_wrapped(|ui| legend_ui(ui, &styles));
        shown
    };
    if shown.response.clicked()
        && let Some(at) = shown.inner
        && let Some(score) = nearest_score(out, chosen, at.x, at.y)
    {
        actions.push(Action::Review(ReviewAction::CutOff(score)));
    }
}

/// The width the legend takes beside the plot: its widest entry and the spacing around it.
fn legend_width(ui: &egui::Ui, styles: &[CurveStyle<'_>]) -> f32 {
    let spacing = ui.spacing().item_spacing.x;
    let widest = styles
        .iter()
        .map(|style| {
            egui::WidgetText::from(RichText::new(&style.name).small())
                .into_galley(
                    ui,
                    Some(egui::TextWrapMode::Extend),
                    f32::INFINITY,
                    egui::TextStyle::Small,
                )
                .size()
                .x
        })
        .fold(0.0, f32::max);
    widest + LEGEND_SAMPLE.x + 3.0 * spacing
}

/// The legend of the PR plot: a stroke of each curve's colour and style, and its name.
fn legend_ui(ui: &mut egui::Ui, styles: &[CurveStyle<'_>]) {
    for style in styles {
        ui.horizontal(|ui| {
            let (rect, _) = ui.allocate_exact_size(LEGEND_SAMPLE, egui::Sense::hover());
            let stroke = egui::Stroke::new(style.width.min(3.0), style.color);
            let y = rect.center().y;
            if style.dashed {
                ui.painter().extend(egui::Shape::dashed_line(
                    &[rect.left_center(), rect.right_center()],
                    stroke,
                    5.0,
                    4.0,
                ));
            } else {
                ui.painter()
                    .line_segment([rect.left_center(), rect.right_center()], stroke);
            }
            ui.painter()
                .circle_filled(egui::pos2(rect.center().x, y), 3.5, style.color);
            ui.label(RichText::new(&style.name).small());
        });
    }
}

/// One PR curve and the mark of where the cut-off stops on it.
fn draw_curve(plot: &mut egui_plot::PlotUi<'_>, style: &CurveStyle<'_>, min_score: f64) {
    plot.line(
        Line::new(style.name.clone(), PlotPoints::from(decimated(style.curve)))
            .color(style.color)
            .width(style.width)
            .style(style.line)
            // A PR curve drops vertically where false positives pile up at one recall: draw it
            // as a line, never as a filled band.
            .allow_band(false),
    );
    if let Some(p) = at_cut_off(style.curve, min_score) {
        plot.points(
            Points::new(style.name.clone(), [p.recall, p.precision])
                .shape(style.mark)
                .radius(5.0)
                .filled(true)
                .color(style.color),
        );
    }
}

/// At most [`CURVE_POINTS_DRAWN`] points of a curve, its first and last included.
fn decimated(curve: &[PrPoint]) -> Vec<[f64; 2]> {
    let step = curve.len().div_ceil(CURVE_POINTS_DRAWN).max(1);
    let mut points: Vec<[f64; 2]> = curve
        .iter()
        .step_by(step)
        .map(|p| [p.recall, p.precision])
        .collect();
    if let Some(last) = curve.last()
        && !(curve.len() - 1).is_multiple_of(step)
    {
        points.push([last.recall, last.precision]);
    }
    points
}

/// The point of a curve where the cut-off stops: the last one scored at or above it.
fn at_cut_off(curve: &[PrPoint], min_score: f64) -> Option<&PrPoint> {
    curve.iter().take_while(|p| p.score >= min_score).last()
}

/// The score of the point of the chosen curve nearest (recall, precision).
fn nearest_score(out: &Outcomes, chosen: f64, recall: f64, precision: f64) -> Option<f64> {
    let curve = out.curves.iter().find(|c| c.threshold_px == chosen)?;
    curve
        .evaluation
        .curve
        .iter()
        .min_by(|a, b| {
            let da = (a.recall - recall).powi(2) + (a.precision - precision).powi(2);
            let db = (b.recall - recall).powi(2) + (b.precision - precision).powi(2);
            da.total_cmp(&db)
        })
        .map(|p| p.score)
}
