//! The "New dataset…" dialog: a folder, a name, the classes, the ground sampling distance and an
//! optional nadir camera become a `dataset.json` ([`crate::ingest::create_dataset`], in a
//! background job), and the new dataset is opened. Works with no dataset open.

use std::path::PathBuf;

use crate::dataset::{Camera, GeometryKind};
use crate::ingest::{IngestError, NewDataset, create_dataset, parse_classes};

use super::super::actions::{Action, JobKey};
use super::super::app::Workbench;
use super::super::messages::Level;
use super::super::opening::Source;
use super::{OwnImagesStep, PathField, PickFor, TransferDone, dialog_origin, outcome_ui};

/// State of the "New dataset…" dialog; the fields hold what the user typed.
pub struct NewDatasetDialog {
    pub open: bool,
    /// The new dataset's folder (created if needed; must not hold a dataset).
    pub folder: String,
    /// Empty: the folder's name.
    pub name: String,
    /// `name:point,name:polygon`, as `stemmark new --classes`.
    pub classes: String,
    /// Millimetres per full-resolution pixel; empty: from the camera, else none.
    pub gsd_mm: String,
    /// Whether the dataset gets a nadir pinhole camera (for landmark maps).
    pub camera: bool,
    pub camera_height_m: String,
    pub fx_px: String,
    /// Empty: the horizontal focal length.
    pub fy_px: String,
    pub cx_px: String,
    pub cy_px: String,
    pub outcome: Option<(Level, String)>,
}

impl Default for NewDatasetDialog {
    fn default() -> Self {
        Self {
            open: false,
            folder: String::new(),
            name: String::new(),
            classes: default_classes_text(),
            gsd_mm: String::new(),
            camera: false,
            camera_height_m: String::new(),
            fx_px: String::new(),
            fy_px: String::new(),
            cx_px: String::new(),
            cy_px: String::new(),
            outcome: None,
        }
    }
}

/// The default classes as the classes field writes them.
fn default_classes_text() -> String {
    crate::dataset::default_classes()
        .iter()
        .map(|c| {
            let kind = match c.geometry {
                GeometryKind::Point => "point",
                GeometryKind::Polygon => "polygon",
            };
            format!("{}:{kind}", c.name)
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// A typed number: `None` when the field is empty, an error naming the field when it is not a
/// finite number.
pub(super) fn optional_number(text: &str, field: &str) -> Result<Option<f64>, String> {
    let text = text.trim();
    if text.is_empty() {
        return Ok(None);
    }
    match text.parse::<f64>() {
        Ok(value) if value.is_finite() => Ok(Some(value)),
        _ => Err(format!("{field}: {text:?} is not a number")),
    }
}

impl NewDatasetDialog {
    /// The folder and what to write into it, from the fields; the error says which field is
    /// wrong.
    pub fn request(&self) -> Result<(PathBuf, NewDataset), String> {
        let folder = self.folder.trim();
        if folder.is_empty() {
            return Err("Type or choose the new dataset's folder first".to_owned());
        }
        let name = Some(self.name.trim().to_owned()).filter(|n| !n.is_empty());
        let classes = if self.classes.trim().is_empty() {
            None
        } else {
            Some(parse_classes(&self.classes).map_err(|e| format!("Classes: {e}"))?)
        };
        let gsd_mm_per_px = optional_number(&self.gsd_mm, "Ground sampling distance")?;
        if let Some(gsd) = gsd_mm_per_px
            && gsd <= 0.0
        {
            return Err(format!(
                "Ground sampling distance: {gsd} mm per pixel must be more than 0"
            ));
        }
        let camera = if self.camera {
            let required = |text: &str, field: &str| {
                optional_number(text, field)?
                    .ok_or_else(|| format!("{field}: a camera needs it (or untick Nadir camera)"))
            };
            let fx_px = required(&self.fx_px, "Focal length x")?;
            Some(Camera {
                height_m: required(&self.camera_height_m, "Camera height")?,
                fx_px,
                fy_px: optional_number(&self.fy_px, "Focal length y")?.unwrap_or(fx_px),
                cx_px: required(&self.cx_px, "Principal point x")?,
                cy_px: required(&self.cy_px, "Principal point y")?,
                extra: Default::default(),
            })
        } else {
            None
        };
        let request = NewDataset {
            name,
            classes,
            gsd_mm_per_px,
            camera,
        };
        Ok((PathBuf::from(folder), request))
    }
}

impl Workbench {
    /// Opens the "New dataset…" dialog (also with no dataset open).
    pub(in crate::gui) fn open_new_dataset(&mut self) {
        self.new_dataset.open = true;
    }

    pub fn new_dataset_dialog(&self) -> &NewDatasetDialog {
        &self.new_dataset
    }

    pub fn new_dataset_dialog_mut(&mut self) -> &mut NewDatasetDialog {
        &mut self.new_dataset
    }

    /// Writes the dialog's dataset in a job; [`Self::new_dataset_created`] opens it.
    pub(in crate::gui) fn create_new_dataset(&mut self) {
        if self.jobs.is_running(JobKey::NewDataset) {
            return;
        }
        let (root, request) = match self.new_dataset.request() {
            Ok(r) => r,
            Err(e) => {
                self.new_dataset_outcome(Err(e));
                return;
            }
        };
        let job = self.jobs.spawn(
            JobKey::NewDataset,
            "Create dataset",
            move |_| {
                create_dataset(&root, &request)
                    .map(|dataset| dataset.root)
                    .map_err(|e| match e {
                        IngestError::DatasetExists { what, path } => format!(
                            "Not created: a dataset exists already here ({what}); open it with \
                             Open dataset… and add sequences with Add sequence…: {}",
                            path.display()
                        ),
                        other => format!("Not created: {other}"),
                    })
            },
            |outcome| Action::Transfer(TransferDone::NewDataset(outcome.and_then(|r| r))),
        );
        match job {
            Ok(()) => self.new_dataset.outcome = None,
            Err(e) => self.new_dataset_outcome(Err(e)),
        }
    }

    /// The dataset is written: it is opened, and the dialog closes.
    pub(super) fn new_dataset_created(&mut self, created: Result<PathBuf, String>) {
        let root = match created {
            Ok(root) => root,
            Err(e) => {
                self.new_dataset_outcome(Err(e));
                return;
            }
        };
        self.new_dataset_outcome(Ok(format!(
            "Created a dataset in {}; opening it (next: add a sequence of its images)",
            root.display()
        )));
        self.new_dataset.open = false;
        self.open(Source::Path(root));
    }

    fn new_dataset_outcome(&mut self, result: Result<String, String>) {
        let outcome = match result {
            Ok(text) => (Level::Info, text),
            Err(text) => (Level::Error, text),
        };
        self.message(outcome.0, outcome.1.clone());
        self.new_dataset.outcome = Some(outcome);
    }
}

/// A text field with its label (for the accessibility tree too) and a hint.
pub(super) fn field_ui(ui: &mut egui::Ui, label: &str, text: &mut String, hint: &str, width: f32) {
    ui.horizontal(|ui| {
        let label = ui.label(label);
        ui.add(
            egui::TextEdit::singleline(text)
                .hint_text(hint)
                .desired_width(width),
        )
        .labelled_by(label.id);
    });
}

/// A path field with a button for the file dialog; true when the button was clicked.
pub(super) fn path_ui(
    ui: &mut egui::Ui,
    label: &str,
    text: &mut String,
    hint: &str,
    button: &str,
) -> bool {
    ui.horizontal(|ui| {
        let label = ui.label(label);
        ui.add(
            egui::TextEdit::singleline(text)
                .hint_text(hint)
                .desired_width(280.0),
        )
        .labelled_by(label.id);
        ui.button(button).clicked()
    })
    .inner
}

pub(super) fn ui(
    dialog: &mut NewDatasetDialog,
    running: bool,
    ui: &mut egui::Ui,
    out: &mut Vec<Action>,
) {
    let mut open = dialog.open;
    let mut create = false;
    let mut pick = false;
    egui::Window::new("New dataset")
        .id(egui::Id::unique("new dataset"))
        .open(&mut open)
        .default_pos(dialog_origin(ui))
        .collapsible(false)
        .default_width(480.0)
        .show(ui.ctx(), |ui| {
            let d = &mut *dialog;
            pick = path_ui(
                ui,
                "Folder",
                &mut d.folder,
                "a new or empty folder",
                "Folder…",
            );
            field_ui(ui, "Name", &mut d.name, "the folder's name", 200.0);
            field_ui(
                ui,
                "Classes",
                &mut d.classes,
                "name:point,name:polygon",
                320.0,
            );
            field_ui(
                ui,
                "Ground sampling distance (mm per pixel)",
                &mut d.gsd_mm,
                "e.g. 0.3; empty: from the camera, else none",
                120.0,
            );
            ui.checkbox(&mut d.camera, "Nadir camera")
                .on_hover_text("A camera looking straight down; landmark maps need it");
            if d.camera {
                ui.indent("camera", |ui| {
                    // Examples, never defaults: every camera differs, so the hints say "e.g."
                    // and which fields must be filled.
                    ui.label(
                        egui::RichText::new(
                            "Required: height, focal length x and principal point (from the \
                             camera's calibration)",
                        )
                        .weak(),
                    );
                    let w = 110.0;
                    field_ui(
                        ui,
                        "Height (m)",
                        &mut d.camera_height_m,
                        "required, e.g. 0.9",
                        w,
                    );
                    field_ui(
                        ui,
                        "Focal length x (px)",
                        &mut d.fx_px,
                        "required, e.g. 3000",
                        w,
                    );
                    field_ui(ui, "Focal length y (px)", &mut d.fy_px, "empty: as x", w);
                    field_ui(
                        ui,
                        "Principal point x (px)",
                        &mut d.cx_px,
                        "required, e.g. 648",
                        w,
                    );
                    field_ui(
                        ui,
                        "Principal point y (px)",
                        &mut d.cy_px,
                        "required, e.g. 483",
                        w,
                    );
                });
            }
            ui.horizontal(|ui| {
                if ui
                    .add_enabled(!running, egui::Button::new("Create"))
                    .clicked()
                {
                    create = true;
                }
                if running {
                    ui.spinner();
                }
            });
            outcome_ui(ui, d.outcome.as_ref());
        });
    dialog.open = open;
    if pick {
        out.push(Action::PickPath {
            purpose: PickFor::OwnImages(PathField::NewDatasetFolder),
            folder: true,
            title: "Folder of the new dataset".into(),
        });
    }
    if create {
        out.push(Action::OwnImages(OwnImagesStep::CreateDataset));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fields_become_a_request_or_name_the_wrong_field() {
        let mut d = NewDatasetDialog {
            folder: "field".into(),
            gsd_mm: "0.3".into(),
            ..NewDatasetDialog::default()
        };
        let (root, request) = d.request().unwrap();
        assert_eq!(root, PathBuf::from("field"));
        assert_eq!(request.gsd_mm_per_px, Some(0.3));
        assert_eq!(request.classes.unwrap().len(), 3);
        d.gsd_mm = "zero".into();
        assert!(
            d.request()
                .unwrap_err()
                .contains("Ground sampling distance")
        );
        d.gsd_mm.clear();
        d.camera = true;
        d.camera_height_m = "0.9".into();
        d.fx_px = "3000".into();
        assert!(d.request().unwrap_err().contains("Principal point x"));
        d.cx_px = "648".into();
        d.cy_px = "483".into();
        let camera = d.request().unwrap().1.camera.unwrap();
        assert_eq!(camera.fy_px, 3000.0);
        d.classes = "crop:line".into();
        assert!(d.request().unwrap_err().starts_with("Classes"));
        d.folder = " ".into();
        assert!(d.request().is_err());
    }
}
