//! COCO JSON, one file per sequence: one-keypoint categories, polygons as `segmentation`.
//!
//! Conventions: `segmentation` vertices and `bbox` are continuous pixels with the origin at the
//! image's top-left corner, as ours; `keypoints` are pixel indices (the centre of the top-left
//! pixel is (0, 0)), so a keypoint is our SEP − (0.5, 0.5) and is read back + (0.5, 0.5).
//! Visibility is always 2. A polygon plant's keypoint is its derived SEP; on import the SEP is
//! re-derived from the segmentation (the keypoint is only used for point classes).

use std::path::Path;

use serde_json::{Value, json};

use crate::dataset::{DatasetMeta, FrameAnnotation, GeometryKind, ImageSize, Plant};
use crate::geometry::Point;
use crate::interop::{
    FrameEntry, InteropError, SequenceAnnotations, known_classes, parse_error, polygon_plant,
    status_from_name, status_name,
};

const FORMAT: &str = "COCO JSON";

/// One sequence as a COCO document. Image ids are 1, 2, … in frame order; category ids 1, 2, …
/// in the dataset's class order; annotation ids 1, 2, … over the sequence.
pub fn to_json(seq: &SequenceAnnotations, meta: &DatasetMeta) -> Value {
    let categories: Vec<Value> = meta
        .classes
        .iter()
        .zip(1u64..)
        .map(|(c, id)| {
            json!({"id": id, "name": c.name, "supercategory": "plant",
                   "keypoints": ["sep"], "skeleton": []})
        })
        .collect();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for (frame, image_id) in seq.frames.iter().zip(1u64..) {
        let ann = &frame.annotation;
        images.push(json!({
            "id": image_id,
            "file_name": frame.image_file,
            "width": ann.image.width,
            "height": ann.image.height,
            "stemmark_status": status_name(ann.status)
        }));
        for plant in &ann.plants {
            let category_id = meta
                .classes
                .iter()
                .position(|c| c.name == plant.class)
                .map_or(0, |i| i as u64 + 1);
            let mut a = json!({
                "id": annotations.len() + 1,
                "image_id": image_id,
                "category_id": category_id,
                "keypoints": [plant.sep[0] - 0.5, plant.sep[1] - 0.5, 2],
                "num_keypoints": 1,
                "iscrowd": 0,
                "attributes": {
                    "uncertain": plant.uncertain,
                    "plant_id": plant.id,
                    "note": plant.note.clone().unwrap_or_default()
                }
            });
            if let Some(poly) = &plant.polygon {
                let flat: Vec<f64> = poly.iter().flat_map(|v| [v[0], v[1]]).collect();
                let (x0, y0, x1, y1) = poly.iter().fold(
                    (
                        f64::INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                    ),
                    |(a, b, c, d), v| (a.min(v[0]), b.min(v[1]), c.max(v[0]), d.max(v[1])),
                );
                let area = crate::geometry::polygon_sep_of(poly).map_or(0.0, |s| s.area_px2);
                a["segmentation"] = json!([flat]);
                a["area"] = json!(area);
                a["bbox"] = json!([x0, y0, x1 - x0, y1 - y0]);
            } else {
                a["area"] = json!(0.0);
                a["bbox"] = json!([plant.sep[0], plant.sep[1], 0.0, 0.0]);
            }
            annotations.push(a);
        }
    }
    json!({
        "info": {"description": format!("{} {}", meta.name, seq.sequence),
                 "stemmark_sequence": seq.sequence, "version": "1.0"},
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": categories
    })
}

fn num(v: Option<&Value>) -> Option<f64> {
    v.and_then(Value::as_f64)
}

/// Reads one COCO file. The sequence is `sequence`, else `info.stemmark_sequence`, else
/// `fallback` (the file's stem). Categories are matched to classes by name; an annotation of a
/// polygon class needs a `segmentation` polygon (RLE masks are refused), one of a point class
/// a keypoint.
pub fn from_json(
    text: &str,
    path: &Path,
    meta: &DatasetMeta,
    sequence: Option<&str>,
    fallback: &str,
) -> Result<SequenceAnnotations, InteropError> {
    let doc: Value = serde_json::from_str(text).map_err(|e| parse_error(FORMAT, path, e))?;
    let list = |key: &str| -> Result<&Vec<Value>, InteropError> {
        doc.get(key)
            .and_then(Value::as_array)
            .ok_or_else(|| parse_error(FORMAT, path, format!("{key} must be a list")))
    };
    let mut categories = Vec::new();
    for c in list("categories")? {
        let (Some(id), Some(name)) = (
            c.get("id").and_then(Value::as_u64),
            c.get("name").and_then(Value::as_str),
        ) else {
            return Err(parse_error(
                FORMAT,
                path,
                "a category needs an id and a name",
            ));
        };
        categories.push((id, name.to_owned()));
    }
    let mut frames: Vec<(u64, FrameEntry)> = Vec::new();
    for img in list("images")? {
        let id = img.get("id").and_then(Value::as_u64);
        let file = img.get("file_name").and_then(Value::as_str);
        let w = img
            .get("width")
            .and_then(Value::as_u64)
            .and_then(|v| u32::try_from(v).ok());
        let h = img
            .get("height")
            .and_then(Value::as_u64)
            .and_then(|v| u32::try_from(v).ok());
        let (Some(id), Some(file), Some(width), Some(height)) = (id, file, w, h) else {
            return Err(parse_error(
                FORMAT,
                path,
                "an image needs id, file_name, width and height",
            ));
        };
        let mut annotation = FrameAnnotation::new(ImageSize { width, height });
        annotation.status = status_from_name(img.get("stemmark_status").and_then(Value::as_str));
        let image_file = file.rsplit(['/', '\\']).next().unwrap_or(file).to_owned();
        let frame = Path::new(&image_file)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        frames.push((
            id,
            FrameEntry {
                frame,
                image_file,
                annotation,
                source: path.to_owned(),
            },
        ));
    }
    for (i, a) in list("annotations")?.iter().enumerate() {
        let where_ = || format!("annotations[{i}]");
        let image_id = a.get("image_id").and_then(Value::as_u64);
        let Some(entry) = frames
            .iter_mut()
            .find(|(id, _)| Some(*id) == image_id)
            .map(|(_, e)| e)
        else {
            return Err(parse_error(
                FORMAT,
                path,
                format!("{}: no image with its image_id", where_()),
            ));
        };
        let category_id = a.get("category_id").and_then(Value::as_u64);
        let Some((_, name)) = categories.iter().find(|(id, _)| Some(*id) == category_id) else {
            return Err(parse_error(
                FORMAT,
                path,
                format!("{}: no category with its category_id", where_()),
            ));
        };
        let Some(class) = meta.class(name) else {
            return Err(InteropError::UnknownClass {
                class: name.clone(),
                known: known_classes(meta),
                path: path.to_owned(),
            });
        };
        let attributes = a.get("attributes");
        let ann = &mut entry.annotation;
        let id = attributes
            .and_then(|at| at.get("plant_id"))
            .and_then(Value::as_u64)
            .filter(|id| ann.plants.iter().all(|p| p.id != *id))
            .unwrap_or_else(|| ann.next_plant_id());
        let mut plant = match class.geometry {
            GeometryKind::Point => {
                let k = a.get("keypoints").and_then(Value::as_array);
                let (Some(x), Some(y)) = (
                    num(k.and_then(|k| k.first())),
                    num(k.and_then(|k| k.get(1))),
                ) else {
                    return Err(parse_error(
                        FORMAT,
                        path,
                        format!("{}: a point class needs keypoints [x, y, v]", where_()),
                    ));
                };
                Plant::point(id, name, Point::new(x + 0.5, y + 0.5))
            }
            GeometryKind::Polygon => {
                let Some(seg) = a.get("segmentation") else {
                    return Err(parse_error(
                        FORMAT,
                        path,
                        format!("{}: a polygon class needs a segmentation", where_()),
                    ));
                };
                let Some(ring) = seg
                    .as_array()
                    .and_then(|s| s.first())
                    .and_then(Value::as_array)
                else {
                    return Err(InteropError::UnsupportedShape {
                        format: FORMAT,
                        shape: "RLE segmentation".to_owned(),
                        label: name.clone(),
                        supported: "polygon segmentations and keypoints",
                        path: path.to_owned(),
                    });
                };
                let coords: Option<Vec<f64>> = ring.iter().map(Value::as_f64).collect();
                let Some(coords) = coords.filter(|c| c.len() % 2 == 0) else {
                    return Err(parse_error(
                        FORMAT,
                        path,
                        format!("{}: a segmentation is [x1, y1, x2, y2, ...]", where_()),
                    ));
                };
                let poly: Vec<[f64; 2]> = coords.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
                polygon_plant(id, name, poly)
            }
        };
        plant.uncertain = attributes
            .and_then(|at| at.get("uncertain"))
            .and_then(Value::as_bool)
            .unwrap_or(false);
        plant.note = attributes
            .and_then(|at| at.get("note"))
            .and_then(Value::as_str)
            .filter(|n| !n.is_empty())
            .map(str::to_owned);
        ann.plants.push(plant);
    }
    let sequence = sequence
        .map(str::to_owned)
        .or_else(|| {
            doc.pointer("/info/stemmark_sequence")
                .and_then(Value::as_str)
                .map(str::to_owned)
        })
        .unwrap_or_else(|| fallback.to_owned());
    Ok(SequenceAnnotations {
        sequence,
        frames: frames.into_iter().map(|(_, e)| e).collect(),
    })
}
