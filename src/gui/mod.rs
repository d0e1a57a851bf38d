//! The egui annotation workbench: the only module that imports egui (feature `gui`).
//!
//! [`run`] opens the window. Where a click becomes an edit: a panel ([`panels`]) or a tool
//! ([`tools`]) pushes an [`actions::Action`]; [`app`]'s frame loop applies the actions once after
//! drawing ([`actions`]); edits go through [`editing`] to the editing service
//! ([`crate::annotate::Document`]), which keeps the undo history and hands them to autosave.
//! The other layers: [`command`] (the user-facing commands, their labels and shortcuts),
//! [`frames`] (frame switching and textures), [`canvas`] (zoom and pan transforms), [`view`]
//! (pixel conversion for the RGB, NIR, NDVI and blend views), [`loader`] (background frame
//! loading with an LRU cache), [`overlay`] (the ground-truth overlay worker), [`predict`] (the
//! model thread, its predictions and their overlay), [`jobs`] (named background jobs),
//! `background` (what they finished, collected once per frame), [`messages`], [`opening`]
//! (sources and the demo dataset), [`transfer`] (the export split, import and export dialogs),
//! [`convert`] (Save as…), [`maps`] (the landmark map view) and [`theme`] (every colour).

pub mod actions;
pub mod app;
mod background;
pub mod canvas;
pub mod command;
pub mod convert;
pub mod editing;
mod floating;
pub mod frames;
pub mod jobs;
pub mod loader;
pub mod maps;
pub mod messages;
pub mod opening;
pub mod overlay;
pub mod panels;
pub mod predict;
pub mod review;
pub mod settings;
pub mod shutdown;
pub mod theme;
pub mod tools;
pub mod train;
pub mod transfer;
pub mod view;

use std::path::PathBuf;

pub use actions::JobKey;
pub use app::Workbench;
pub use command::Command;
pub use opening::Source;

/// The folder of the built-in demo dataset: `demo` in the user's data folder
/// (`$XDG_DATA_HOME/stemmark/demo` on Linux).
pub fn demo_dir() -> anyhow::Result<PathBuf> {
    let dirs = directories::ProjectDirs::from("org", "stemmark", "stemmark")
        .ok_or_else(|| anyhow::anyhow!("cannot find the user's data folder (is HOME set?)"))?;
    Ok(dirs.data_dir().join("demo"))
}

/// Opens the workbench window on `dataset`, or on the built-in demo dataset when `None`
/// (generated on first run into the user's data folder, with a progress display). Returns when
/// the window is closed; every edit is on disk by then.
pub fn run(dataset: Option<PathBuf>) -> anyhow::Result<()> {
    let source = match dataset {
        Some(path) => Source::Path(path),
        None => Source::Demo(demo_dir()?),
    };
    let mut app = Workbench::new(source)?;
    let settings_path = settings::ViewSettings::path();
    if let Some(path) = &settings_path {
        settings::ViewSettings::load(path).apply_to(&mut app);
    }
    let stop = shutdown::watch_signals(app.repaint.clone())
        .map_err(|e| anyhow::anyhow!("cannot watch for termination signals: {e}"))?;
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("stemmark")
            .with_app_id("stemmark")
            .with_inner_size(FIRST_SIZE)
            .with_drag_and_drop(true),
        ..eframe::NativeOptions::default()
    };
    let window = Window {
        app,
        stop,
        settings_path,
        fitted: false,
    };
    eframe::run_native(
        "stemmark",
        options,
        Box::new(move |_cc| Ok(Box::new(window))),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}

/// The first window's size, where the monitor has room for it.
const FIRST_SIZE: [f32; 2] = [1440.0, 900.0];

/// The workbench in its window: a termination signal closes it like its close button.
struct Window {
    app: Workbench,
    stop: shutdown::StopRequest,
    /// Where the view settings are kept between launches.
    settings_path: Option<PathBuf>,
    /// The first window was made to fit its monitor.
    fitted: bool,
}

impl Window {
    /// On a monitor smaller than the first window (a 1280 × 720 laptop), shrinks the window to
    /// fit it with room for the desktop's panels, once, as soon as the monitor's size is known.
    fn fit_to_monitor(&mut self, ctx: &egui::Context) {
        if self.fitted {
            return;
        }
        let Some(monitor) = ctx.input(|i| i.viewport().monitor_size) else {
            return;
        };
        self.fitted = true;
        let [w, h] = FIRST_SIZE;
        let fit = egui::vec2(w.min(monitor.x * 0.94), h.min(monitor.y * 0.88));
        if fit.x < w || fit.y < h {
            ctx.send_viewport_cmd(egui::ViewportCommand::InnerSize(fit));
            let at = egui::pos2((monitor.x - fit.x) / 2.0, (monitor.y - fit.y) / 4.0);
            ctx.send_viewport_cmd(egui::ViewportCommand::OuterPosition(at));
        }
    }
}

impl eframe::App for Window {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if self.stop.is_set() {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        self.fit_to_monitor(ui.ctx());
        self.app.ui(ui);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        self.app.flush_before_exit();
        if let Some(path) = &self.settings_path
            && let Err(e) = settings::ViewSettings::of(&self.app).save(path)
        {
            tracing::warn!("cannot keep the view settings, {e}: {}", path.display());
        }
    }
}
