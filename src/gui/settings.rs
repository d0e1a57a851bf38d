//! The view settings kept between launches (view, adjustments, overlay, σ, markers), as JSON in
//! the user's configuration folder. Only the window ([`super::run`]) reads and writes them, so
//! that tests build the app from its defaults.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::app::Workbench;
use super::view::{Adjust, MarkerStyle, ViewMode};

/// What is kept; a file that lacks a field (older, or edited by hand) keeps the default for it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewSettings {
    pub view: String,
    pub brightness: f32,
    pub contrast: f32,
    pub gamma: f32,
    pub blend: f32,
    pub overlay: bool,
    pub overlay_opacity: f32,
    /// The σ last chosen; `None` takes each dataset's default.
    pub sigma_px: Option<f64>,
    pub marker_radius: f32,
    pub safe_palette: bool,
    /// Predictions folders opened in review mode, most recent first: "Compare with" offers them.
    pub recent_predictions: Vec<PathBuf>,
}

impl Default for ViewSettings {
    fn default() -> Self {
        let adjust = Adjust::default();
        let markers = MarkerStyle::default();
        Self {
            view: ViewMode::default().name().to_owned(),
            brightness: adjust.brightness,
            contrast: adjust.contrast,
            gamma: adjust.gamma,
            blend: adjust.blend,
            overlay: false,
            overlay_opacity: 0.6,
            sigma_px: None,
            marker_radius: markers.radius_ui,
            safe_palette: markers.safe_palette,
            recent_predictions: Vec::new(),
        }
    }
}

impl ViewSettings {
    /// The file in the user's configuration folder (`$XDG_CONFIG_HOME/stemmark/view.json`).
    pub fn path() -> Option<PathBuf> {
        directories::ProjectDirs::from("org", "stemmark", "stemmark")
            .map(|dirs| dirs.config_dir().join("view.json"))
    }

    /// The settings in `path`; the defaults when there is no such file or it does not parse
    /// (with a warning naming it).
    pub fn load(path: &Path) -> Self {
        match std::fs::read(path) {
            Ok(bytes) => serde_json::from_slice(&bytes).unwrap_or_else(|e| {
                tracing::warn!("ignoring the view settings, {e}: {}", path.display());
                Self::default()
            }),
            Err(_) => Self::default(),
        }
    }

    /// Writes the settings atomically into `path`, creating its folder.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let bytes = serde_json::to_vec_pretty(self).map_err(std::io::Error::other)?;
        crate::dataset::io::write_atomic(path, &bytes)
    }

    /// The settings the app shows now.
    pub fn of(app: &Workbench) -> Self {
        Self {
            view: app.mode.name().to_owned(),
            brightness: app.adjust.brightness,
            contrast: app.adjust.contrast,
            gamma: app.adjust.gamma,
            blend: app.adjust.blend,
            overlay: app.overlay.enabled,
            overlay_opacity: app.overlay.opacity,
            sigma_px: Some(app.overlay.sigma_px),
            marker_radius: app.markers.radius_ui,
            safe_palette: app.markers.safe_palette,
            recent_predictions: app.recent_prediction_folders().to_vec(),
        }
    }

    /// Gives the app these settings (values out of range are brought into it).
    pub fn apply_to(&self, app: &mut Workbench) {
        if let Some(mode) = ViewMode::from_setting(&self.view) {
            app.mode = mode;
        }
        app.set_recent_prediction_folders(self.recent_predictions.clone());
        let finite = |v: f32, default: f32| if v.is_finite() { v } else { default };
        let defaults = Adjust::default();
        app.adjust = Adjust {
            brightness: finite(self.brightness, defaults.brightness).clamp(-1.0, 1.0),
            contrast: finite(self.contrast, defaults.contrast).clamp(0.1, 5.0),
            gamma: finite(self.gamma, defaults.gamma).clamp(0.2, 5.0),
            blend: finite(self.blend, defaults.blend).clamp(0.0, 1.0),
        };
        app.overlay.enabled = self.overlay;
        app.overlay.opacity = finite(self.overlay_opacity, 0.6).clamp(0.0, 1.0);
        app.kept_sigma_px = self
            .sigma_px
            .filter(|s| s.is_finite())
            .map(|s| s.clamp(1.0, 60.0));
        if let Some(sigma) = app.kept_sigma_px {
            app.overlay.sigma_px = sigma;
        }
        let range = MarkerStyle::RADIUS_RANGE_UI;
        app.markers = MarkerStyle {
            radius_ui: finite(self.marker_radius, 6.0).clamp(*range.start(), *range.end()),
            safe_palette: self.safe_palette,
        };
    }
}
