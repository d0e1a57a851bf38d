//! A new dataset: its classes from the command line and its `dataset.json`.

use std::path::Path;

use super::IngestError;
use crate::dataset::{
    Camera, ClassDef, Dataset, DatasetError, DatasetMeta, GeometryKind, save_dataset_meta,
};

/// Colours given to classes that are not among the defaults, in turn.
const PALETTE: [&str; 8] = [
    "#0074d9", "#ffdc00", "#7fdbff", "#b10dc9", "#39cccc", "#01ff70", "#85144b", "#aaaaaa",
];

/// Classes from `name:point,name:polygon`: the default classes keep their colours, others get
/// one of a palette in turn.
pub fn parse_classes(spec: &str) -> Result<Vec<ClassDef>, IngestError> {
    let defaults = crate::dataset::default_classes();
    let mut classes: Vec<ClassDef> = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, kind) = item.split_once(':').unwrap_or((item, "point"));
        let name = name.trim();
        let geometry = match kind.trim() {
            "point" => GeometryKind::Point,
            "polygon" => GeometryKind::Polygon,
            other => {
                return Err(IngestError::refused(format!(
                    "class {name:?}: geometry {other:?} is neither point nor polygon \
                     (write classes as name:point or name:polygon)"
                )));
            }
        };
        if name.is_empty() || name.contains(char::is_whitespace) {
            return Err(IngestError::refused(format!(
                "class name {name:?} must be non-empty and without spaces"
            )));
        }
        if classes.iter().any(|c| c.name == name) {
            return Err(IngestError::refused(format!(
                "class {name:?} is given twice"
            )));
        }
        let color = defaults
            .iter()
            .find(|d| d.name == name)
            .and_then(|d| d.color.clone())
            .unwrap_or_else(|| {
                let others = classes
                    .iter()
                    .filter(|c| defaults.iter().all(|d| d.name != c.name))
                    .count();
                PALETTE
                    .get(others % PALETTE.len())
                    .copied()
                    .unwrap_or("#aaaaaa")
                    .to_owned()
            });
        classes.push(ClassDef::new(name, geometry, &color));
    }
    if classes.is_empty() {
        return Err(IngestError::refused("no classes given"));
    }
    Ok(classes)
}

/// What `stemmark new` is told; everything left out takes the defaults of DESIGN §2 and §6.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NewDataset {
    /// Default: the folder's name.
    pub name: Option<String>,
    /// Default: sugar_beet (point), dicot_weed (point), grass_weed (polygon).
    pub classes: Option<Vec<ClassDef>>,
    /// Millimetres per full-resolution pixel. Default: from the camera (height / focal length)
    /// when one is given, else none (evaluation thresholds are then in pixels).
    pub gsd_mm_per_px: Option<f64>,
    pub camera: Option<Camera>,
}

impl NewDataset {
    /// The `dataset.json` this describes for a dataset in `root`.
    pub fn meta(&self, root: &Path) -> DatasetMeta {
        let name = self
            .name
            .clone()
            .unwrap_or_else(|| crate::dataset::tree::folder_name(root));
        let mut meta = DatasetMeta::new(if name.is_empty() { "dataset" } else { &name });
        if let Some(classes) = &self.classes {
            meta.classes = classes.clone();
        }
        meta.camera = self.camera.clone();
        meta.gsd_mm_per_px = self.gsd_mm_per_px.or_else(|| {
            self.camera
                .as_ref()
                .map(|c| c.height_m * 1000.0 / c.fx_px)
                .filter(|g| g.is_finite() && *g > 0.0)
        });
        meta
    }
}

/// Writes a new dataset's `dataset.json` into `root` (created if needed) and opens it. Refuses a
/// folder that holds a dataset already (`dataset.json`, `sequences/`, or the plantcentroids
/// layout); an invalid description (a camera with a focal length of 0) is refused and nothing is
/// written.
pub fn create_dataset(root: &Path, request: &NewDataset) -> Result<Dataset, IngestError> {
    for (what, path) in [
        ("dataset.json", root.join("dataset.json")),
        ("sequences/", root.join("sequences")),
        ("a plantcentroids folder", root.join("rgb_undistorted")),
    ] {
        if path.exists() {
            return Err(IngestError::DatasetExists { what, path });
        }
    }
    if root.is_file() {
        return Err(IngestError::refused(format!(
            "the dataset path is a file, not a folder: {}",
            root.display()
        )));
    }
    let meta = request.meta(root);
    if let Some(camera) = &meta.camera {
        let violations = crate::dataset::check_camera(camera);
        if !violations.is_empty() {
            return Err(DatasetError::Invalid {
                path: root.join("dataset.json"),
                violations: crate::dataset::error::Violations(violations),
            }
            .into());
        }
    }
    save_dataset_meta(root, &meta)?;
    Ok(Dataset::open(root)?)
}
