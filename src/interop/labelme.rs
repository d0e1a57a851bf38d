//! LabelMe JSON, one file per image: `point` and `polygon` shapes, `flags.uncertain`.
//!
//! Coordinates are LabelMe's (Qt scene) pixels: the origin at the top-left corner of the image,
//! as ours, so they are written and read unchanged.

use std::path::Path;

use serde_json::{Map, Value, json};

use crate::dataset::{DatasetMeta, FrameAnnotation, GeometryKind, ImageSize, Plant};
use crate::interop::{
    FrameEntry, InteropError, known_classes, parse_error, polygon_plant, status_from_name,
    status_name,
};

const FORMAT: &str = "LabelMe JSON";
/// The LabelMe version we write (the format of 5.x).
pub const LABELME_VERSION: &str = "5.4.1";
const STATUSES: [&str; 3] = ["in_progress", "done", "reviewed"];

/// One frame as a LabelMe document. The image path is relative to where our exporter puts the
/// file (`<out>/<sequence>/<frame>.json`), `imageData` is left out (null).
pub fn to_json(entry: &FrameEntry) -> Value {
    let ann = &entry.annotation;
    let shapes: Vec<Value> = ann
        .plants
        .iter()
        .map(|p| {
            let (shape_type, points) = match &p.polygon {
                Some(poly) => (
                    "polygon",
                    poly.iter().map(|v| json!([v[0], v[1]])).collect(),
                ),
                None => ("point", vec![json!([p.sep[0], p.sep[1]])]),
            };
            json!({
                "label": p.class,
                "points": points,
                "group_id": p.id,
                "description": p.note.clone().unwrap_or_default(),
                "shape_type": shape_type,
                "flags": {"uncertain": p.uncertain},
                "mask": null
            })
        })
        .collect();
    let flags: Map<String, Value> = STATUSES
        .iter()
        .map(|s| ((*s).to_owned(), Value::Bool(status_name(ann.status) == *s)))
        .collect();
    json!({
        "version": LABELME_VERSION,
        "flags": flags,
        "shapes": shapes,
        "imagePath": entry.image_file,
        "imageData": null,
        "imageHeight": ann.image.height,
        "imageWidth": ann.image.width
    })
}

/// Reads one LabelMe file. Shapes other than `point` and `polygon` (rectangle, circle, line,
/// linestrip, mask, …) are an error naming the file and the shape; so is a label that is not a
/// class of `meta`, or a shape whose type does not fit its class's geometry. Plant ids come
/// from `group_id` (1, 2, … where it is missing or repeated).
pub fn from_json(text: &str, path: &Path, meta: &DatasetMeta) -> Result<FrameEntry, InteropError> {
    let doc: Value = serde_json::from_str(text).map_err(|e| parse_error(FORMAT, path, e))?;
    let field = |key: &str| doc.get(key);
    let dim = |key: &str| -> Result<u32, InteropError> {
        field(key)
            .and_then(Value::as_u64)
            .and_then(|v| u32::try_from(v).ok())
            .filter(|&v| v > 0)
            .ok_or_else(|| parse_error(FORMAT, path, format!("{key} must be a positive integer")))
    };
    let image = ImageSize {
        width: dim("imageWidth")?,
        height: dim("imageHeight")?,
    };
    let image_file = field("imagePath")
        .and_then(Value::as_str)
        .map(|p| p.rsplit(['/', '\\']).next().unwrap_or(p).to_owned())
        .ok_or_else(|| parse_error(FORMAT, path, "imagePath is missing"))?;
    let frame = Path::new(&image_file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut ann = FrameAnnotation::new(image);
    let flags = field("flags").and_then(Value::as_object);
    let status = STATUSES
        .iter()
        .rev()
        .find(|s| flags.and_then(|f| f.get(**s)).and_then(Value::as_bool) == Some(true))
        .copied();
    let has_status_flags = flags.is_some_and(|f| STATUSES.iter().any(|s| f.contains_key(*s)));
    ann.status = match status {
        Some(s) => status_from_name(Some(s)),
        None if has_status_flags => status_from_name(Some("unlabelled")),
        None => status_from_name(None),
    };
    let shapes = field("shapes")
        .and_then(Value::as_array)
        .ok_or_else(|| parse_error(FORMAT, path, "shapes must be a list"))?;
    for (i, shape) in shapes.iter().enumerate() {
        let label = shape
            .get("label")
            .and_then(Value::as_str)
            .ok_or_else(|| parse_error(FORMAT, path, format!("shapes[{i}] has no label")))?;
        let shape_type = shape
            .get("shape_type")
            .and_then(Value::as_str)
            .unwrap_or("polygon");
        if !matches!(shape_type, "point" | "polygon") {
            return Err(InteropError::UnsupportedShape {
                format: FORMAT,
                shape: shape_type.to_owned(),
                label: label.to_owned(),
                supported: "point and polygon",
                path: path.to_owned(),
            });
        }
        let Some(class) = meta.class(label) else {
            return Err(InteropError::UnknownClass {
                class: label.to_owned(),
                known: known_classes(meta),
                path: path.to_owned(),
            });
        };
        let points = shape
            .get("points")
            .and_then(Value::as_array)
            .ok_or_else(|| parse_error(FORMAT, path, format!("shapes[{i}] has no points")))?;
        let mut vertices = Vec::with_capacity(points.len());
        for p in points {
            let xy = p.as_array().and_then(|a| {
                Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]).filter(|_| a.len() == 2)
            });
            let Some(xy) = xy else {
                return Err(parse_error(
                    FORMAT,
                    path,
                    format!("shapes[{i}]: a point must be [x, y] numbers"),
                ));
            };
            vertices.push(xy);
        }
        let wanted = if shape_type == "point" {
            GeometryKind::Point
        } else {
            GeometryKind::Polygon
        };
        if class.geometry != wanted {
            return Err(parse_error(
                FORMAT,
                path,
                format!(
                    "shapes[{i}]: class {label} is annotated with a {:?} shape, not a {shape_type}",
                    class.geometry
                ),
            ));
        }
        let id = shape
            .get("group_id")
            .and_then(Value::as_u64)
            .filter(|id| ann.plants.iter().all(|p| p.id != *id))
            .unwrap_or_else(|| ann.next_plant_id());
        let mut plant = match wanted {
            GeometryKind::Point => {
                let [x, y] = match vertices.as_slice() {
                    [one] => *one,
                    _ => {
                        return Err(parse_error(
                            FORMAT,
                            path,
                            format!("shapes[{i}]: a point shape needs exactly one point"),
                        ));
                    }
                };
                Plant::point(id, label, crate::geometry::Point::new(x, y))
            }
            GeometryKind::Polygon => polygon_plant(id, label, vertices),
        };
        plant.uncertain = shape
            .get("flags")
            .and_then(|f| f.get("uncertain"))
            .and_then(Value::as_bool)
            .unwrap_or(false);
        plant.note = shape
            .get("description")
            .and_then(Value::as_str)
            .filter(|d| !d.is_empty())
            .map(str::to_owned);
        ann.plants.push(plant);
    }
    Ok(FrameEntry {
        frame,
        image_file,
        annotation: ann,
        source: path.to_owned(),
    })
}
