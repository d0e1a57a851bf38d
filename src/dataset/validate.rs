//! Checking a whole dataset and listing every problem found, without changing anything.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::dataset::document;
use crate::dataset::error::size_of;
use crate::dataset::error::{DatasetError, Size, Violation, Violations};
use crate::dataset::frame_image::{nir_values, nonzero_pixel_centres, read_png, rgb_values};
use crate::dataset::model::{Camera, DatasetMeta, FrameAnnotation, GeometryKind, ImageSize};
use crate::dataset::poses::{POSES_FILE, read_poses};
use crate::dataset::prediction_file::load_predictions;
use crate::dataset::scan::{self, Issue};
use crate::dataset::tree::{Dataset, Frame, Layout, Sequence};
use crate::geometry::polygon_sep_of;

/// One problem: the file, where in it (a JSON pointer, for JSON files), and what is wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    pub path: PathBuf,
    pub pointer: Option<String>,
    pub message: String,
}

impl fmt::Display for Problem {
    /// `path: pointer: message`, or `path: message` without a pointer.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.pointer {
            Some(pointer) => write!(f, "{}: {pointer}: {}", self.path.display(), self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

/// Everything [`validate_dataset`] found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ValidationReport {
    pub root: PathBuf,
    /// `None` when `root` is not a dataset at all.
    pub layout: Option<Layout>,
    pub sequences: usize,
    pub frames: usize,
    /// In a stable order: dataset and sequence files first, then frame by frame, then poses,
    /// then predictions.
    pub problems: Vec<Problem>,
    /// What does not stop the dataset from being used but is worth knowing (frames without a
    /// pose, poses without a camera), counted in one line per file.
    pub warnings: Vec<Problem>,
}

impl ValidationReport {
    pub fn is_ok(&self) -> bool {
        self.problems.is_empty()
    }
}

impl fmt::Display for ValidationReport {
    /// One line per problem, then a summary line.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for problem in &self.problems {
            writeln!(f, "{problem}")?;
        }
        for warning in &self.warnings {
            writeln!(f, "warning: {warning}")?;
        }
        let n = self.problems.len();
        write!(
            f,
            "{n} problem{} in {} sequence{} and {} frame{}: {}",
            if n == 1 { "" } else { "s" },
            self.sequences,
            if self.sequences == 1 { "" } else { "s" },
            self.frames,
            if self.frames == 1 { "" } else { "s" },
            self.root.display()
        )
    }
}

/// Checks the dataset at `path` (any layout [`Dataset::open`] reads) and lists every problem, not
/// just the first:
///
/// - `dataset.json` and each `sequence.json`: schema (of the declared version), unique class
///   names, sequence id matching its folder (`A_W4` and `A-W4` match);
/// - file names: not UTF-8 (reported, never skipped silently); NIR images or annotations without
///   an RGB image; frames in another format than PNG;
/// - each frame, in parallel: RGB and NIR exist, decode (a truncated PNG is found) and have the
///   same size and a usable pixel format; the annotation passes its schema and
///   [`check_annotation`] against the RGB image's size; plantcentroids: the label image decodes
///   and has the RGB image's size;
/// - every `*.json` under `predictions/`, if that folder exists: schema and finite numbers.
///
/// Reads only; never writes or creates anything.
pub fn validate_dataset(path: &Path) -> ValidationReport {
    let scanned = match scan::scan(path) {
        Ok(scanned) => scanned,
        Err(error) => {
            return ValidationReport {
                root: path.to_owned(),
                layout: None,
                sequences: 0,
                frames: 0,
                problems: problems_of(&error, path),
                warnings: Vec::new(),
            };
        }
    };
    let dataset = &scanned.dataset;
    let mut problems: Vec<Problem> = scanned
        .issues
        .iter()
        .flat_map(|issue| match issue {
            Issue::Fatal(error) => problems_of(error, &dataset.root),
            Issue::Warning { path, message } => vec![Problem {
                path: path.clone(),
                pointer: None,
                message: message.clone(),
            }],
        })
        .collect();
    let meta = scanned.meta_loaded.then_some(&dataset.meta);
    let frames: Vec<&Frame> = dataset.sequences.iter().flat_map(|s| &s.frames).collect();
    let frame_problems: Vec<Problem> = frames
        .par_iter()
        .flat_map_iter(|frame| check_frame(dataset, meta, frame))
        .collect();
    problems.extend(frame_problems);
    if let Some(camera) = meta.and_then(|m| m.camera.as_ref()) {
        let path = dataset.root.join("dataset.json");
        problems.extend(check_camera(camera).into_iter().map(|v| Problem {
            path: path.clone(),
            pointer: Some(v.pointer),
            message: v.message,
        }));
    }
    let mut warnings = Vec::new();
    if dataset.layout == Layout::Native {
        for sequence in &dataset.sequences {
            check_poses(dataset, meta, sequence, &mut problems, &mut warnings);
        }
    }
    problems.extend(check_predictions_folder(&dataset.root.join("predictions")));
    ValidationReport {
        root: dataset.root.clone(),
        layout: Some(dataset.layout),
        sequences: dataset.sequences.len(),
        frames: frames.len(),
        problems,
        warnings,
    }
}

/// The problems an error stands for: one per violation for schema and content errors.
pub fn problems_of(error: &DatasetError, fallback: &Path) -> Vec<Problem> {
    let path = error.path().unwrap_or(fallback).to_owned();
    match error {
        DatasetError::Schema { violations, .. } | DatasetError::Invalid { violations, .. } => {
            violations
                .0
                .iter()
                .map(|v| Problem {
                    path: path.clone(),
                    pointer: (!v.pointer.is_empty()).then(|| v.pointer.clone()),
                    message: v.message.clone(),
                })
                .collect()
        }
        other => vec![Problem {
            message: message_without_path(&other.to_string(), &path),
            path,
            pointer: None,
        }],
    }
}

/// An error's message without the path it ends with (` in <path>` or `: <path>`), since a
/// [`Problem`] shows the path first.
fn message_without_path(message: &str, path: &Path) -> String {
    let shown = path.display().to_string();
    match message.strip_suffix(shown.as_str()) {
        Some(rest) => {
            let rest = rest.trim_end();
            let rest = rest
                .strip_suffix(" in")
                .or_else(|| rest.strip_suffix(':'))
                .unwrap_or(rest);
            rest.to_owned()
        }
        None => message.to_owned(),
    }
}

fn check_frame(dataset: &Dataset, meta: Option<&DatasetMeta>, frame: &Frame) -> Vec<Problem> {
    let mut problems = Vec::new();
    let mut report = |error: DatasetError| problems.extend(problems_of(&error, &frame.rgb));
    let rgb = read_png(&frame.rgb, "RGB image").map_err(&mut report).ok();
    let nir = read_png(&frame.nir, "NIR image").map_err(&mut report).ok();
    let rgb_size = rgb.as_ref().map(|i| ImageSize {
        width: i.width(),
        height: i.height(),
    });
    if let (Some(rgb), Some(nir)) = (&rgb, &nir)
        && (rgb.width(), rgb.height()) != (nir.width(), nir.height())
    {
        report(DatasetError::RgbNirSizeMismatch {
            rgb: frame.rgb.clone(),
            rgb_size: Size(rgb.width(), rgb.height()),
            nir: frame.nir.clone(),
            nir_size: Size(nir.width(), nir.height()),
        });
    }
    if let Some(rgb) = &rgb
        && let Err(error) = rgb_values(rgb, &frame.rgb)
    {
        report(error);
    }
    if let Some(nir) = &nir
        && let Err(error) = nir_values(nir, &frame.nir)
    {
        report(error);
    }
    if !frame.annotation.exists() {
        return problems;
    }
    match dataset.layout {
        Layout::Native => {
            let path = &frame.annotation;
            let loaded = document::parse_file::<FrameAnnotation>(path);
            match loaded {
                Ok(mut ann) => {
                    let violations = check_annotation(&mut ann, meta, rgb_size);
                    if !violations.is_empty() {
                        report(DatasetError::Invalid {
                            path: path.clone(),
                            violations: Violations(violations),
                        });
                    }
                }
                Err(error) => report(error),
            }
        }
        Layout::PlantCentroids => match read_png(&frame.annotation, "label image") {
            Ok(label) => {
                let label_size = ImageSize {
                    width: label.width(),
                    height: label.height(),
                };
                if let Some(rgb_size) = rgb_size.filter(|s| *s != label_size) {
                    report(DatasetError::LabelSizeMismatch {
                        label: frame.annotation.clone(),
                        label_size: size_of(label_size),
                        rgb: frame.rgb.clone(),
                        rgb_size: size_of(rgb_size),
                    });
                }
                if let Err(error) = nonzero_pixel_centres(&label, &frame.annotation) {
                    report(error);
                }
            }
            Err(error) => report(error),
        },
    }
    problems
}

/// The names of up to `n` items, then how many more.
fn first_few<'a>(names: impl ExactSizeIterator<Item = &'a str>, n: usize) -> String {
    let total = names.len();
    let shown: Vec<&str> = names.take(n).collect();
    if total > n {
        format!("{}, and {} more", shown.join(", "), total - n)
    } else {
        shown.join(", ")
    }
}

/// The camera block's values that georeferencing cannot use (DESIGN §4.6): the height above the
/// ground and the focal lengths must be finite and above 0, the principal point finite. Pointers
/// are JSON pointers into `dataset.json` (`/camera/height_m`); messages name the field's meaning
/// and the value found.
///
/// The schema already refuses most of these in a file; this also holds for a camera built in
/// code, and is what `stemmark landmarks` checks before georeferencing.
pub fn check_camera(camera: &Camera) -> Vec<Violation> {
    let positive = [
        (
            "height_m",
            camera.height_m,
            "the camera's height above the ground, in metres,",
        ),
        (
            "fx_px",
            camera.fx_px,
            "the horizontal focal length, in pixels,",
        ),
        (
            "fy_px",
            camera.fy_px,
            "the vertical focal length, in pixels,",
        ),
    ];
    let finite = [
        ("cx_px", camera.cx_px, "the principal point's x, in pixels,"),
        ("cy_px", camera.cy_px, "the principal point's y, in pixels,"),
    ];
    let mut violations = Vec::new();
    for (field, value, what) in positive {
        if !(value.is_finite() && value > 0.0) {
            violations.push(Violation::new(
                format!("/camera/{field}"),
                format!("{what} must be a finite number above 0, not {value}"),
            ));
        }
    }
    for (field, value, what) in finite {
        if !value.is_finite() {
            violations.push(Violation::new(
                format!("/camera/{field}"),
                format!("{what} must be a finite number, not {value}"),
            ));
        }
    }
    violations
}

/// A sequence's `poses.csv`, if it has one: the file reads (a bad row is a problem naming its
/// line); every pose names a frame of the sequence (a problem); frames without a pose are one
/// counted warning; poses without a camera block in `dataset.json` are a warning (no map can be
/// built from them).
fn check_poses(
    dataset: &Dataset,
    meta: Option<&DatasetMeta>,
    sequence: &Sequence,
    problems: &mut Vec<Problem>,
    warnings: &mut Vec<Problem>,
) {
    let path = sequence.dir.join(POSES_FILE);
    if !path.is_file() {
        return;
    }
    let table = match read_poses(&path) {
        Ok(table) => table,
        Err(error) => {
            problems.push(Problem {
                path: error.path().to_owned(),
                pointer: error.line().map(|line| format!("line {line}")),
                message: error.message(),
            });
            return;
        }
    };
    let coverage = table.coverage(sequence.frames.iter().map(|f| f.name.as_str()));
    for (frame, line) in &coverage.unknown_frames {
        problems.push(Problem {
            path: path.clone(),
            pointer: Some(format!("line {line}")),
            message: format!(
                "a pose for frame {frame:?}, which sequence {} does not have",
                sequence.id()
            ),
        });
    }
    if !coverage.frames_without_pose.is_empty() {
        let missing = &coverage.frames_without_pose;
        warnings.push(Problem {
            path: path.clone(),
            pointer: None,
            message: format!(
                "{} of {} frames have no pose and are left out of landmark maps: {}",
                missing.len(),
                sequence.frames.len(),
                first_few(missing.iter().map(String::as_str), 5)
            ),
        });
    }
    if meta.is_some_and(|m| m.camera.is_none()) {
        warnings.push(Problem {
            path: dataset.root.join("dataset.json"),
            pointer: Some("/camera".to_owned()),
            message: format!(
                "sequence {} has poses but the dataset has no camera block (height_m, fx_px, \
                 fy_px, cx_px, cy_px): no landmark map can be built",
                sequence.id()
            ),
        });
    }
}

fn check_predictions_folder(dir: &Path) -> Vec<Problem> {
    if !dir.is_dir() {
        return Vec::new();
    }
    let mut files = Vec::new();
    let mut problems = Vec::new();
    // Folders are followed through symbolic links, so the depth is bounded against loops.
    const MAX_DEPTH: usize = 8;
    let mut pending = vec![(dir.to_owned(), 0)];
    while let Some((folder, depth)) = pending.pop() {
        let mut issues = Vec::new();
        match scan::list_dir(&folder, &mut issues) {
            Ok(entries) => {
                for entry in entries {
                    if entry.is_dir {
                        if depth < MAX_DEPTH {
                            pending.push((entry.path, depth + 1));
                        }
                    } else if entry.name.to_ascii_lowercase().ends_with(".json") {
                        files.push(entry.path);
                    }
                }
            }
            Err(error) => problems.extend(problems_of(&error, &folder)),
        }
        for issue in issues {
            if let Issue::Fatal(error) = issue {
                problems.extend(problems_of(&error, &folder));
            }
        }
    }
    files.sort();
    let file_problems: Vec<Problem> = files
        .par_iter()
        .flat_map_iter(|path| match load_predictions(path) {
            Ok(_) => Vec::new(),
            Err(error) => problems_of(&error, path),
        })
        .collect();
    problems.extend(file_problems);
    problems
}

/// Checks one frame's annotation beyond its schema and re-derives each polygon plant's SEP as the
/// polygon's area centroid (DESIGN §4.1), in place. Returns every violation found:
///
/// - `image` equals `image_size` (the RGB image's size), when given;
/// - plant ids are unique in the frame (the second and later uses are reported);
/// - each polygon is valid (≥ 3 distinct vertices, area above 0.5 px², not self-intersecting);
///   an invalid one keeps its stored `sep`; no vertex lies more than the image's width (height)
///   left of or right of (above or below) the image;
/// - each SEP is finite and inside the image, borders included: 0 ≤ x ≤ width, 0 ≤ y ≤ height;
/// - with `meta`: each class is defined in `dataset.json`, and a plant with a polygon has a class
///   of polygon geometry, a plant without one a class of point geometry.
///
/// Messages name the plant id; pointers are JSON pointers into the annotation file.
pub fn check_annotation(
    ann: &mut FrameAnnotation,
    meta: Option<&DatasetMeta>,
    image_size: Option<ImageSize>,
) -> Vec<Violation> {
    let mut violations = Vec::new();
    if let Some(image) = image_size.filter(|s| *s != ann.image) {
        violations.push(Violation::new(
            "/image",
            format!(
                "the annotation's image size {} differs from the RGB image's {}",
                size_of(ann.image),
                size_of(image)
            ),
        ));
    }
    let width = f64::from(ann.image.width);
    let height = f64::from(ann.image.height);
    let mut first_use: HashMap<u64, usize> = HashMap::new();
    for (i, plant) in ann.plants.iter_mut().enumerate() {
        let at = format!("/plants/{i}");
        let id = plant.id;
        if let Some(&first) = first_use.get(&id) {
            violations.push(Violation::new(
                format!("{at}/id"),
                format!("duplicate plant id {id} (first used at /plants/{first})"),
            ));
        } else {
            first_use.insert(id, i);
        }
        if let Some(polygon) = &plant.polygon {
            // A vertex may lie outside the image (a region cut by the border), but not further
            // out than the image's own size: such a vertex is a typo or a broken file.
            if let Some((k, v)) = polygon.iter().enumerate().find(|(_, v)| {
                v[0].is_finite()
                    && v[1].is_finite()
                    && (!(-width..=2.0 * width).contains(&v[0])
                        || !(-height..=2.0 * height).contains(&v[1]))
            }) {
                violations.push(Violation::new(
                    format!("{at}/polygon/{k}"),
                    format!(
                        "plant {id}: vertex {k} ({}, {}) is far outside the {} image (more than \
                         the image's size beyond its border)",
                        v[0],
                        v[1],
                        size_of(ann.image)
                    ),
                ));
            }
            match polygon_sep_of(polygon) {
                Ok(sep) => plant.sep = sep.centroid.into(),
                Err(reason) => violations.push(Violation::new(
                    format!("{at}/polygon"),
                    format!("plant {id} has an invalid polygon: {reason}"),
                )),
            }
        }
        let [x, y] = plant.sep;
        if !(x.is_finite() && y.is_finite()) {
            violations.push(Violation::new(
                format!("{at}/sep"),
                format!("plant {id}: the SEP [{x}, {y}] is not a pair of finite numbers"),
            ));
        } else if !((0.0..=width).contains(&x) && (0.0..=height).contains(&y)) {
            violations.push(Violation::new(
                format!("{at}/sep"),
                format!(
                    "plant {id}: the SEP ({x}, {y}) is outside the {} image",
                    size_of(ann.image)
                ),
            ));
        }
        let Some(meta) = meta else { continue };
        match meta.class(&plant.class) {
            None => {
                let known: Vec<&str> = meta.classes.iter().map(|c| c.name.as_str()).collect();
                violations.push(Violation::new(
                    format!("{at}/class"),
                    format!(
                        "plant {id}: unknown class \"{}\" (dataset.json defines {})",
                        plant.class,
                        known.join(", ")
                    ),
                ));
            }
            Some(class) => match (class.geometry, plant.polygon.is_some()) {
                (GeometryKind::Polygon, false) => violations.push(Violation::new(
                    format!("{at}/class"),
                    format!(
                        "plant {id}: class \"{}\" is annotated with a polygon, this plant has none",
                        class.name
                    ),
                )),
                (GeometryKind::Point, true) => violations.push(Violation::new(
                    format!("{at}/polygon"),
                    format!(
                        "plant {id}: class \"{}\" is annotated with a point, this plant has a polygon",
                        class.name
                    ),
                )),
                _ => {}
            },
        }
    }
    violations
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::model::Extra;

    fn camera(height_m: f64, fx_px: f64, fy_px: f64, cx_px: f64, cy_px: f64) -> Camera {
        Camera {
            height_m,
            fx_px,
            fy_px,
            cx_px,
            cy_px,
            extra: Extra::new(),
        }
    }

    #[test]
    fn a_usable_camera_passes() {
        assert!(check_camera(&camera(0.9, 3000.0, 3000.0, 648.0, -2.0)).is_empty());
    }

    #[test]
    fn each_unusable_value_is_named() {
        let pointers = |c: &Camera| -> Vec<String> {
            check_camera(c).into_iter().map(|v| v.pointer).collect()
        };
        assert_eq!(
            pointers(&camera(0.0, 3000.0, 3000.0, 1.0, 1.0)),
            ["/camera/height_m"]
        );
        assert_eq!(
            pointers(&camera(f64::INFINITY, -1.0, 0.0, f64::NAN, 1.0)),
            [
                "/camera/height_m",
                "/camera/fx_px",
                "/camera/fy_px",
                "/camera/cx_px"
            ]
        );
        let message = &check_camera(&camera(0.9, 3000.0, 3000.0, 1.0, f64::NAN))[0].message;
        assert!(
            message.contains("principal point") && message.contains("NaN"),
            "{message}"
        );
    }
}
