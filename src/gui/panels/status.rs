//! The status bar (pointer position and pixel values, zoom, frame status, saving, timings, the
//! cache and the running jobs) and the help window with every shortcut.

use super::super::actions::{Action, Setting};
use super::super::app::Workbench;
use super::super::command::Command;
use super::super::messages::{Level, count};
use super::super::theme;
use super::status_name;

/// How to move about the frame, for whoever has not read the help.
const NAVIGATION_HINT: &str = "Wheel or pinch zooms · right-drag or two-finger scroll pans";

pub(super) fn status_ui(app: &Workbench, ui: &mut egui::Ui) {
    ui.horizontal_wrapped(|ui| {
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
                    if let (Some([r, g, b]), Some(&n)) = (rgb.map(|c| [c[0], c[1], c[2]]), nir) {
                        // Each file's own units: an 8-bit RGB beside a 16-bit NIR reads 0–255.
                        let image = &t.image;
                        let [r, g, b] = [r, g, b].map(|v| image.in_file_units(0, v));
                        let n = image.in_file_units(1, n);
                        ui.label(format!("R {r} G {g} B {b} NIR {n}"))
                            .on_hover_text(format!(
                                "Pixel values as stored: RGB {}-bit, NIR {}-bit",
                                image.source_depth[0], image.source_depth[1]
                            ));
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
        if let Some(problem) = app.messages.save_status() {
            ui.colored_label(theme::level_color(Level::Error), problem);
        } else {
            let saved = if app.document().is_some_and(|d| d.read_only.is_some()) {
                "Read-only"
            } else if app.all_saved() {
                "All changes saved"
            } else {
                "Saving…"
            };
            ui.label(saved);
        }
        if let Some(ms) = app.last_switch().and_then(|s| s.on_screen_ms) {
            ui.separator();
            ui.label(format!("Frame shown in {ms:.0} ms"));
        }
        let (bytes, frames) = app.cache_usage();
        ui.separator();
        ui.label(format!(
            "Cache {}, {} MiB",
            count(frames, "frame", "frames"),
            bytes >> 20
        ));
        ui.separator();
        ui.weak(NAVIGATION_HINT)
            .on_hover_text("F1 lists every shortcut");
        for job in app.running_jobs() {
            ui.separator();
            ui.spinner();
            let text = match job.fraction {
                Some(f) => format!("{} {:.0} %", job.name, f * 100.0),
                None => format!("{} ({:.0} s)", job.name, job.seconds),
            };
            ui.label(text);
        }
    });
}

/// The shortcuts, in a modal window: it scrolls, Esc (or F1, or a click beside it) closes it,
/// and no key or click reaches the workbench behind it meanwhile.
pub(super) fn help_ui(app: &Workbench, ui: &mut egui::Ui, out: &mut Vec<Action>) {
    if !app.help_open {
        return;
    }
    // The window fits the screen, whatever its size: the keys in a column of their own, each
    // command's name above its description, wrapped (a three-column grid of unwrapped text was
    // wider than 1280 px and was cut on both sides).
    let screen = ui.ctx().content_rect();
    let width = (screen.width() - 64.0).clamp(260.0, 640.0);
    let keys_width = (width * 0.32).min(190.0);
    let text_width = width - keys_width - 24.0;
    let modal = egui::Modal::new(egui::Id::unique("shortcuts")).show(ui.ctx(), |ui| {
        ui.set_width(width);
        ui.heading("Shortcuts");
        egui::ScrollArea::vertical()
            .max_height((screen.height() - 140.0).max(120.0))
            .show(ui, |ui| {
                let row = |ui: &mut egui::Ui, keys: &str, what: &str, more: &str| {
                    ui.add_sized(
                        [keys_width, 0.0],
                        egui::Label::new(egui::RichText::new(keys).strong()).wrap(),
                    );
                    ui.vertical(|ui| {
                        ui.set_max_width(text_width);
                        ui.add(egui::Label::new(what).wrap());
                        if !more.is_empty() {
                            ui.add(egui::Label::new(egui::RichText::new(more).weak()).wrap());
                        }
                    });
                    ui.end_row();
                };
                egui::Grid::new("shortcuts")
                    .striped(true)
                    .num_columns(2)
                    .min_col_width(keys_width)
                    .max_col_width(text_width)
                    .show(ui, |ui| {
                        for command in Command::all().into_iter().filter(|c| c.is_listed()) {
                            let mut keys = command.shortcut_text(ui.ctx()).unwrap_or_default();
                            if command == Command::Redo
                                && let Some(alt) = Command::RedoAlt.shortcut_text(ui.ctx())
                            {
                                keys = format!("{keys} or {alt}");
                            }
                            row(ui, &keys, &command.label(), &command.tooltip());
                        }
                        for (keys, what) in [
                            ("Enter", "Close the polygon being drawn"),
                            ("Backspace", "Remove the polygon's last vertex"),
                            ("Esc", "Cancel the polygon, or clear the selection"),
                            (
                                "Mouse wheel, Ctrl + wheel or pinch",
                                "Zoom about the cursor",
                            ),
                            (
                                "Right drag, middle drag, Space + drag, or two-finger scroll",
                                "Pan",
                            ),
                            ("Drag on empty canvas (select tool)", "Select with a box"),
                            ("Shift + click", "Add to or remove from the selection"),
                        ] {
                            row(ui, keys, what, "");
                        }
                    });
            });
        ui.separator();
        if ui
            .button("Close")
            .on_hover_text("Esc or F1 close it too")
            .clicked()
        {
            ui.close();
        }
    });
    if modal.should_close() {
        out.push(Action::Set(Setting::HelpClosed));
    }
}
