//! LabelMe JSON, one file per image: `point` and `polygon` shapes, `flags.uncertain`.
//!
//! Coordinates are LabelMe's (Qt scene) pixels: the origin at the top-left corner of the image,
//! as ours, so they are written and read unchanged.

use std::path::Path;

use serde::Serialize;
use serde_json::Value;

use crate::dataset::{FrameAnnotation, GeometryKind, ImageSize, Plant};
use crate::interop::{
    FrameEntry, InteropError, PlantIds, ReadContext, ShapeOrigin, parse_error, polygon_plant,
    split_document, status_from_name, status_name,
};

pub(super) const FORMAT: &str = "LabelMe JSON";
/// The LabelMe version we write (the format of 5.x).
pub const LABELME_VERSION: &str = "5.4.1";
const STATUSES: [&str; 3] = ["in_progress", "done", "reviewed"];

/// One frame as a LabelMe document, `image_path` its `imagePath` (relative to the JSON file's
/// folder, so that LabelMe opens the image); `imageData` is left out (null). The shapes are
/// serialized one by one as the document is written, never held as a whole.
pub fn to_json<'a>(entry: &'a FrameEntry, image_path: &'a str) -> impl Serialize + 'a {
    let ann = &entry.annotation;
    let status = status_name(ann.status);
    LabelmeFile {
        version: LABELME_VERSION,
        flags: FileFlags {
            in_progress: status == STATUSES[0],
            done: status == STATUSES[1],
            reviewed: status == STATUSES[2],
        },
        shapes: Shapes(&ann.plants),
        image_path,
        image_data: None,
        image_height: ann.image.height,
        image_width: ann.image.width,
    }
}

/// The keys in the order LabelMe itself writes them.
#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct LabelmeFile<'a> {
    version: &'static str,
    flags: FileFlags,
    shapes: Shapes<'a>,
    image_path: &'a str,
    image_data: Option<&'a str>,
    image_height: u32,
    image_width: u32,
}

/// The frame status as LabelMe's image flags, in [`STATUSES`] order.
#[derive(Serialize)]
struct FileFlags {
    in_progress: bool,
    done: bool,
    reviewed: bool,
}

struct Shapes<'a>(&'a [Plant]);

impl Serialize for Shapes<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.0.iter().map(|p| {
            let (shape_type, points) = match &p.polygon {
                Some(poly) => ("polygon", Points::Polygon(poly)),
                None => ("point", Points::Point([p.sep])),
            };
            Shape {
                label: &p.class,
                points,
                group_id: p.id,
                description: p.note.as_deref().unwrap_or_default(),
                shape_type,
                flags: ShapeFlags {
                    uncertain: p.uncertain,
                },
                mask: None,
            }
        }))
    }
}

#[derive(Serialize)]
struct Shape<'a> {
    label: &'a str,
    points: Points<'a>,
    group_id: u64,
    description: &'a str,
    shape_type: &'static str,
    flags: ShapeFlags,
    mask: Option<&'a str>,
}

#[derive(Serialize)]
#[serde(untagged)]
enum Points<'a> {
    Polygon(&'a [[f64; 2]]),
    Point([[f64; 2]; 1]),
}

#[derive(Serialize)]
struct ShapeFlags {
    uncertain: bool,
}

/// Reads one LabelMe file. A shape that cannot be imported (a type other than `point` and
/// `polygon`, a label that is no class of the dataset, a type that does not fit its class's
/// geometry, bad points) is left out and listed in `ctx` (an error naming the file and the shape
/// when strict). Plant ids come from `group_id` (the next free id where it is missing or
/// repeated).
pub fn from_json(
    text: &str,
    path: &Path,
    ctx: &mut ReadContext<'_>,
) -> Result<FrameEntry, InteropError> {
    // The shapes are parsed one at a time: a frame of 170,000 plants, whole as a value, took nine
    // times its file.
    let (doc, shapes) = split_document(text, "shapes", FORMAT, path)?;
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
    let shapes = shapes.ok_or_else(|| parse_error(FORMAT, path, "shapes must be a list"))?;
    let mut ids = PlantIds::default();
    let mut origins = Vec::new();
    let mut left_out = 0;
    for (i, raw) in shapes.into_iter().enumerate() {
        let shape: Value =
            serde_json::from_str(raw.get()).map_err(|e| parse_error(FORMAT, path, e))?;
        let shape = &shape;
        let label = shape.get("label").and_then(Value::as_str).unwrap_or("");
        match shape_plant(shape, i, path, ctx, &mut ids) {
            Ok(mut plant) => {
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
                origins.push(ShapeOrigin {
                    index: i,
                    label: label.to_owned(),
                });
            }
            Err(error) => {
                ctx.leave_out(path, Some(i), label, error)?;
                left_out += 1;
            }
        }
    }
    Ok(FrameEntry {
        frame,
        image_file,
        annotation: ann,
        source: path.to_owned(),
        origins,
        image_path: None,
        left_out,
    })
}

/// The plant of shape `i`, or why it cannot be one.
fn shape_plant(
    shape: &Value,
    i: usize,
    path: &Path,
    ctx: &mut ReadContext<'_>,
    ids: &mut PlantIds,
) -> Result<Plant, InteropError> {
    let label = shape
        .get("label")
        .and_then(Value::as_str)
        .ok_or_else(|| parse_error(FORMAT, path, format!("shapes[{i}] has no label")))?;
    let shape_type = shape
        .get("shape_type")
        .and_then(Value::as_str)
        .unwrap_or("polygon");
    let wanted = match shape_type {
        "point" => GeometryKind::Point,
        "polygon" => GeometryKind::Polygon,
        _ => {
            return Err(InteropError::UnsupportedShape {
                format: FORMAT,
                shape: shape_type.to_owned(),
                label: label.to_owned(),
                supported: "point and polygon",
                path: path.to_owned(),
            });
        }
    };
    let class = ctx.class_for(label, wanted, path)?;
    let points = shape
        .get("points")
        .and_then(Value::as_array)
        .ok_or_else(|| parse_error(FORMAT, path, format!("shapes[{i}] has no points")))?;
    ctx.check_vertex_count(points.len(), path)?;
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
    let id = ids.take(shape.get("group_id").and_then(Value::as_u64));
    Ok(match wanted {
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
            Plant::point(id, &class.name, crate::geometry::Point::new(x, y))
        }
        GeometryKind::Polygon => polygon_plant(id, &class.name, vertices),
    })
}
