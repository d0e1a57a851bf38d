//! The model's panel section, its likelihood overlay and its predicted SEPs on the canvas.

use egui::{Align2, FontId, Pos2, Rect, RichText, Shape, Stroke, Vec2};

use super::super::actions::{Action, Setting};
use super::super::app::Workbench;
use super::super::canvas::Transform;
use super::super::command::Command;
use super::super::panels::command_button;
use super::super::panels::toggle;
use super::super::theme;
use super::{SCORE_LABEL_MIN_ZOOM, SEPS_LISTED, overlay_colors};
use crate::detection::Detection;
use crate::geometry::Point;

/// The "Model" section of the side panel.
pub(in crate::gui) fn model_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    ui.heading("Model");
    if app.model.is_loading() {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label("Loading the model…");
        });
    }
    match &app.model.loaded {
        Some(model) => {
            ui.label(RichText::new(&model.origin).strong())
                .on_hover_text(format!(
                    "Input downsampled by {}, padded to a multiple of {}; loaded in {:.0} ms; \
                     runs on {}",
                    model.info.downsample, model.info.stride, model.load_ms, model.engine
                ));
            if !model.info.description.is_empty() {
                ui.label(RichText::new(&model.info.description).weak());
            }
        }
        None => {
            ui.label("The built-in model (loaded on the first run)");
        }
    }
    ui.horizontal_wrapped(|ui| {
        command_button(out, ui, Command::RunModelOnFrame);
        command_button(out, ui, Command::RunModelOnSequence);
    });
    ui.horizontal(|ui| {
        let label = ui.label("Model file");
        let mut path = app.model.path_input.clone();
        let typed = ui
            .add(
                egui::TextEdit::singleline(&mut path)
                    .hint_text("an .onnx file")
                    .desired_width(120.0),
            )
            .labelled_by(label.id)
            .on_hover_text("Type a model's path and press Load model… (no file dialog needed)")
            .changed();
        if typed {
            out.push(Action::Set(Setting::ModelPath(path)));
        }
    });
    ui.horizontal_wrapped(|ui| {
        command_button(out, ui, Command::LoadModel);
        command_button(out, ui, Command::UseBuiltinModel);
    });
    let predictions = Command::TogglePredictions;
    toggle(ui, out, app.model.show, &predictions.label(), predictions);
    let (mut opacity, mut fit_colours) = (app.model.opacity, app.model.fit_colours);
    ui.add(egui::Slider::new(&mut opacity, 0.0..=1.0).text("Map opacity"));
    ui.checkbox(&mut fit_colours, "Colours fit the map")
        .on_hover_text(
            "Spread the colours from 0 to the map's highest value (the legend says it) instead \
             of 0 to 1: a model whose peaks stay low is then visible",
        );
    if (opacity, fit_colours) != (app.model.opacity, app.model.fit_colours) {
        out.push(Action::Set(Setting::ModelOverlay {
            opacity,
            fit_colours,
        }));
    }

    run_progress_ui(app, ui, out);
    if let Some((level, text)) = &app.model.outcome {
        ui.label(RichText::new(text).color(theme::level_color(*level)));
    }

    let key = app.current_key();
    if key.as_ref().is_some_and(|k| app.model.is_pending(k)) {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label("Running the model on this frame…");
        });
    }
    match app.prediction_of_current_frame() {
        Some(prediction) => {
            let n = prediction.seps.len();
            ui.label(format!(
                "{n} predicted SEP{}",
                if n == 1 { "" } else { "s" }
            ));
            ui.label(format!("Inference {:.0} ms", prediction.inference_ms))
                .on_hover_text(
                    "Downsampling, network and SEP extraction of this frame, without decoding",
                );
            if app
                .current_key()
                .is_some_and(|key| app.prediction_from_cache(&key))
            {
                ui.label("Read from the cache").on_hover_text(
                    "Predicted by this model in an earlier session from the same image files, \
                     kept in the dataset's .stemmark/predictions folder",
                );
            }
            let mut seps: Vec<&Detection> = prediction.seps.iter().collect();
            seps.sort_by(|a, b| b.score.total_cmp(&a.score));
            egui::CollapsingHeader::new("Predicted SEPs")
                .id_salt("predicted_seps")
                .default_open(false)
                .show(ui, |ui| {
                    for sep in seps.iter().take(SEPS_LISTED) {
                        ui.label(
                            RichText::new(format!(
                                "({:.1}, {:.1}) score {:.2}",
                                sep.position.x, sep.position.y, sep.score
                            ))
                            .color(theme::PREDICTION),
                        );
                    }
                    if seps.len() > SEPS_LISTED {
                        ui.label(format!("… and {} more", seps.len() - SEPS_LISTED));
                    }
                });
        }
        None => {
            ui.label("No prediction for this frame");
            if let Some(ms) = app.model.last_inference_ms {
                ui.label(format!("Last inference {ms:.0} ms"));
            }
        }
    }
    ui.separator();
}

fn run_progress_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    let Some(run) = &app.model.run else {
        return;
    };
    let (done, total, failed) = (run.done(), run.total, run.failed());
    let elapsed = run.started.elapsed().as_secs_f64();
    let rate = if elapsed > 0.0 {
        done as f64 / elapsed
    } else {
        0.0
    };
    let left = if rate > 0.0 && done < total {
        format!(", {:.0} s left", (total - done) as f64 / rate)
    } else {
        String::new()
    };
    let failures = if failed > 0 {
        format!(", {failed} failed")
    } else {
        String::new()
    };
    ui.label(format!("Running the model on {}", run.sequence));
    ui.add(
        egui::ProgressBar::new(run.fraction())
            .text(format!("{done} / {total} frames{failures}{left}")),
    );
    let stopping = run.is_cancelled();
    let cancel = ui
        .add_enabled(
            !stopping,
            egui::Button::new(if stopping {
                "Stopping…"
            } else {
                "Cancel run"
            }),
        )
        .on_hover_text("Stop after the frame in flight; what is predicted stays")
        .clicked();
    if cancel {
        out.push(Action::CancelModelRun);
    }
}

/// The likelihood overlay of the frame on screen, over `[0, w·k] × [0, h·k]` of the image.
pub(in crate::gui) fn paint_overlay(app: &Workbench, painter: &egui::Painter, t: &Transform) {
    if !app.prediction_overlay_on_screen() {
        return;
    }
    let (Some(texture), Some(prediction)) = (&app.model.texture, app.prediction_of_current_frame())
    else {
        return;
    };
    let (w, h) = prediction.extent_in_image();
    let rect = Rect::from_min_max(
        t.ui_from_image(Point::new(0.0, 0.0)),
        t.ui_from_image(Point::new(w, h)),
    );
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    let alpha = (app.model.opacity.clamp(0.0, 1.0) * 255.0).round() as u8;
    painter.image(
        texture.id(),
        rect,
        uv,
        egui::Color32::from_white_alpha(alpha),
    );
    let raise = if app.mode == super::super::view::ViewMode::Ndvi {
        64.0
    } else {
        0.0
    };
    likelihood_legend(
        painter,
        painter.clip_rect(),
        raise,
        "Predicted likelihood (transparent at 0)",
        app.prediction_overlay_top(),
    );
}

/// The predicted SEPs: hollow diamonds (annotations are dots), scores when zoomed in.
pub(in crate::gui) fn paint_seps(app: &Workbench, painter: &egui::Painter, t: &Transform) {
    if !app.model.show {
        return;
    }
    let Some(prediction) = app.prediction_of_current_frame() else {
        return;
    };
    let clip = painter.clip_rect().expand(20.0);
    let outline = Stroke::new(4.0, theme::MARKER_OUTLINE);
    let stroke = Stroke::new(2.0, theme::PREDICTION);
    let labels = t.zoom >= SCORE_LABEL_MIN_ZOOM;
    let r = 8.0;
    for sep in &prediction.seps {
        let c = t.ui_from_image(sep.position);
        if !clip.contains(c) {
            continue;
        }
        let diamond = vec![
            c + Vec2::new(0.0, -r),
            c + Vec2::new(r, 0.0),
            c + Vec2::new(0.0, r),
            c + Vec2::new(-r, 0.0),
        ];
        painter.add(Shape::closed_line(diamond.clone(), outline));
        painter.add(Shape::closed_line(diamond, stroke));
        if labels {
            let text = format!("{:.2}", sep.score);
            let at = c + Vec2::new(r + 2.0, r + 2.0);
            let font = FontId::proportional(12.0);
            painter.text(
                at + Vec2::splat(1.0),
                Align2::LEFT_TOP,
                &text,
                font.clone(),
                theme::MARKER_OUTLINE,
            );
            painter.text(at, Align2::LEFT_TOP, &text, font, theme::PREDICTION);
        }
    }
}

/// The colour bar of a likelihood overlay (the model's, or a review map's), bottom right of the
/// canvas (raised by `raise` points above another legend).
pub(in crate::gui) fn likelihood_legend(
    painter: &egui::Painter,
    rect: Rect,
    raise: f32,
    title: &str,
    top: f32,
) {
    let colors = overlay_colors();
    let top_label = if top >= 1.0 {
        "1".to_owned()
    } else {
        format!("{top:.2} (max)")
    };
    crate::gui::panels::colour_bar_legend(
        painter,
        rect,
        raise,
        |t| {
            let index = (t * 255.0).round() as usize;
            let [r, g, b, _] = colors.get(index).copied().unwrap_or_default();
            [r, g, b]
        },
        &[(0.0, "0"), (1.0, top_label.as_str())],
        title,
    );
}
