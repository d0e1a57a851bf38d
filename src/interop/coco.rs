//! COCO JSON, one file per sequence: one-keypoint categories, polygons as `segmentation`.
//!
//! Conventions: `segmentation` vertices and `bbox` are continuous pixels with the origin at the
//! image's top-left corner, as ours; `keypoints` are pixel indices (the centre of the top-left
//! pixel is (0, 0)), so a keypoint is our SEP − (0.5, 0.5) and is read back + (0.5, 0.5).
//! Visibility is always 2. A polygon plant's keypoint is its derived SEP; on import the SEP is
//! re-derived from the segmentation (the keypoint is only used for point classes). Point plants
//! are written with the area (2σ)², σ the dataset's sigma in full-resolution pixels, so that
//! pycocotools' keypoint similarity has a scale. Files written by datumaro (and so CVAT's COCO
//! export) put keypoints on the corner origin instead: see [`CocoOrigin`].

use std::collections::HashMap;
use std::path::Path;

use serde::Serialize;
use serde_json::Value;

use crate::dataset::{DatasetMeta, FrameAnnotation, GeometryKind, ImageSize, Plant};
use crate::geometry::Point;
use crate::interop::{
    FrameEntry, InteropError, PlantIds, ReadContext, SequenceAnnotations, ShapeOrigin, parse_error,
    polygon_plant, split_document, status_from_name, status_name,
};

pub(super) const FORMAT: &str = "COCO JSON";

/// One sequence as a COCO document. Image ids are 1, 2, … in frame order; category ids 1, 2, …
/// in the dataset's class order; annotation ids 1, 2, … over the sequence.
/// Keypoints are at `origin`: `Centre` (pixel indices, COCO's own tools and detectron2; the
/// default) or `Corner` (continuous coordinates, as datumaro and CVAT read and pass them on:
/// export with it for a COCO file that goes through datumaro into CVAT); `Auto` is `Centre`. The
/// file says which in `info.stemmark_keypoint_origin`, which our import reads.
pub fn to_json<'a>(
    seq: &'a SequenceAnnotations,
    meta: &'a DatasetMeta,
    origin: CocoOrigin,
) -> impl Serialize + 'a {
    let corner = origin == CocoOrigin::Corner;
    CocoFile {
        info: Info {
            description: format!("{} {}", meta.name, seq.sequence),
            stemmark_sequence: &seq.sequence,
            version: "1.0",
            stemmark_keypoint_origin: if corner { ORIGIN_CORNER } else { ORIGIN_CENTRE },
        },
        licenses: [],
        images: seq
            .frames
            .iter()
            .zip(1u64..)
            .map(|(frame, id)| Image {
                id,
                file_name: &frame.image_file,
                width: frame.annotation.image.width,
                height: frame.annotation.image.height,
                stemmark_status: status_name(frame.annotation.status),
            })
            .collect(),
        annotations: Annotations {
            seq,
            meta,
            shift: if corner { 0.0 } else { 0.5 },
        },
        categories: meta
            .classes
            .iter()
            .zip(1u64..)
            .map(|(c, id)| CategoryOut {
                id,
                name: &c.name,
                supercategory: "plant",
                keypoints: ["sep"],
                skeleton: [],
            })
            .collect(),
    }
}

#[derive(Serialize)]
struct CocoFile<'a> {
    info: Info<'a>,
    licenses: [(); 0],
    images: Vec<Image<'a>>,
    annotations: Annotations<'a>,
    categories: Vec<CategoryOut<'a>>,
}

#[derive(Serialize)]
struct Info<'a> {
    description: String,
    stemmark_sequence: &'a str,
    version: &'static str,
    stemmark_keypoint_origin: &'static str,
}

#[derive(Serialize)]
struct Image<'a> {
    id: u64,
    file_name: &'a str,
    width: u32,
    height: u32,
    stemmark_status: &'static str,
}

#[derive(Serialize)]
struct CategoryOut<'a> {
    id: u64,
    name: &'a str,
    supercategory: &'static str,
    keypoints: [&'static str; 1],
    skeleton: [(); 0],
}

/// Every plant of the sequence as an annotation, made one by one as the file is written (a
/// sequence can hold millions). Ids 1, 2, … over the sequence, keypoints shifted by `shift`.
struct Annotations<'a> {
    seq: &'a SequenceAnnotations,
    meta: &'a DatasetMeta,
    shift: f64,
}

impl Serialize for Annotations<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let plants = self
            .seq
            .frames
            .iter()
            .zip(1u64..)
            .flat_map(|(frame, image_id)| {
                frame.annotation.plants.iter().map(move |p| (image_id, p))
            });
        serializer.collect_seq(
            plants
                .zip(1u64..)
                .map(|((image_id, plant), id)| self.annotation(id, image_id, plant)),
        )
    }
}

impl<'a> Annotations<'a> {
    fn annotation(&self, id: u64, image_id: u64, plant: &'a Plant) -> Annotation<'a> {
        let category_id = self
            .meta
            .classes
            .iter()
            .position(|c| c.name == plant.class)
            .map_or(0, |i| i as u64 + 1);
        let (segmentation, area, bbox) = if let Some(poly) = &plant.polygon {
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
            (Some([flat]), area, [x0, y0, x1 - x0, y1 - y0])
        } else {
            // A point has no extent, but COCO's keypoint evaluation scales its tolerance by the
            // square root of the area: give it the square of twice the dataset's sigma
            // (full-resolution pixels), the ground truth's own scale, and the box of it.
            let side = 2.0 * self.meta.default_sigma_px * f64::from(self.meta.network_downsample);
            let bbox = [
                plant.sep[0] - side / 2.0,
                plant.sep[1] - side / 2.0,
                side,
                side,
            ];
            (None, side * side, bbox)
        };
        Annotation {
            id,
            image_id,
            category_id,
            keypoints: (plant.sep[0] - self.shift, plant.sep[1] - self.shift, 2),
            num_keypoints: 1,
            iscrowd: 0,
            attributes: Attributes {
                uncertain: plant.uncertain,
                plant_id: plant.id,
                note: plant.note.as_deref().unwrap_or_default(),
            },
            segmentation,
            area,
            bbox,
        }
    }
}

#[derive(Serialize)]
struct Annotation<'a> {
    id: u64,
    image_id: u64,
    category_id: u64,
    keypoints: (f64, f64, u8),
    num_keypoints: u8,
    iscrowd: u8,
    attributes: Attributes<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    segmentation: Option<[Vec<f64>; 1]>,
    area: f64,
    bbox: [f64; 4],
}

#[derive(Serialize)]
struct Attributes<'a> {
    uncertain: bool,
    plant_id: u64,
    note: &'a str,
}

fn num(v: Option<&Value>) -> Option<f64> {
    v.and_then(Value::as_f64)
}

/// `info.stemmark_keypoint_origin` of our export: keypoints at pixel centres, or corners.
const ORIGIN_CENTRE: &str = "centre";
const ORIGIN_CORNER: &str = "corner";

/// Which origin a COCO file's keypoints use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CocoOrigin {
    /// Pixel indices unless the file looks written by datumaro or CVAT (annotations with an
    /// `occluded` attribute): then continuous coordinates.
    #[default]
    Auto,
    /// Continuous coordinates, the origin at the top-left corner of the top-left pixel (ours,
    /// datumaro's and so CVAT's COCO export).
    Corner,
    /// Pixel indices: the centre of the top-left pixel is (0, 0) (COCO's keypoint tools,
    /// detectron2, our export).
    Centre,
}

/// A category: its name and the index of the keypoint that is the SEP (`None`: the category has
/// several keypoints, none named `sep`).
struct Category {
    id: u64,
    name: String,
    sep_keypoint: Option<usize>,
    keypoints: usize,
}

/// Reads one COCO file. The sequence is `sequence`, else `info.stemmark_sequence`, else
/// `fallback` (the file's stem). Categories are matched to classes by name; an annotation of a
/// polygon class needs a `segmentation` polygon (the ring of largest area where there are
/// several; RLE masks are left out), one of a point class a labelled keypoint (visibility 1 or
/// 2; the keypoint named `sep` of a category with several). Duplicate image or category ids
/// refuse the file (they would send annotations to the wrong frame or class).
pub fn from_json(
    text: &str,
    path: &Path,
    ctx: &mut ReadContext<'_>,
    sequence: Option<&str>,
    fallback: &str,
) -> Result<SequenceAnnotations, InteropError> {
    // The annotations are parsed one at a time: a sequence of 170,000 plants, whole as a value,
    // took nine times its file.
    let (doc, annotations) = split_document(text, "annotations", FORMAT, path)?;
    let list = |key: &str| -> Result<&Vec<Value>, InteropError> {
        doc.get(key)
            .and_then(Value::as_array)
            .ok_or_else(|| parse_error(FORMAT, path, format!("{key} must be a list")))
    };
    let mut categories: HashMap<u64, Category> = HashMap::new();
    let mut duplicate_categories = Vec::new();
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
        let names: Vec<&str> = c
            .get("keypoints")
            .and_then(Value::as_array)
            .map(|k| k.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let sep_keypoint = match names.len() {
            0 | 1 => Some(0),
            _ => names.iter().position(|n| n.eq_ignore_ascii_case("sep")),
        };
        let category = Category {
            id,
            name: name.to_owned(),
            sep_keypoint,
            keypoints: names.len(),
        };
        if let Some(first) = categories.insert(id, category) {
            duplicate_categories.push(format!("{id} ({} and {name})", first.name));
        }
    }
    if !duplicate_categories.is_empty() {
        return Err(parse_error(
            FORMAT,
            path,
            format!(
                "duplicate category ids: {}; each category needs an id of its own",
                duplicate_categories.join(", ")
            ),
        ));
    }
    let mut frames: Vec<FrameEntry> = Vec::new();
    let mut frame_of_image: HashMap<u64, usize> = HashMap::new();
    let mut duplicate_images = Vec::new();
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
        if let Some(&first) = frame_of_image.get(&id) {
            let first = frames
                .get(first)
                .map(|f| f.image_file.clone())
                .unwrap_or_default();
            duplicate_images.push(format!("{id} ({first} and {file})"));
            continue;
        }
        let mut annotation = FrameAnnotation::new(ImageSize { width, height });
        annotation.status = status_from_name(img.get("stemmark_status").and_then(Value::as_str));
        let image_file = file.rsplit(['/', '\\']).next().unwrap_or(file).to_owned();
        let frame = Path::new(&image_file)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        frame_of_image.insert(id, frames.len());
        frames.push(FrameEntry {
            frame,
            image_file,
            annotation,
            source: path.to_owned(),
            origins: Vec::new(),
            image_path: None,
            left_out: 0,
        });
    }
    if !duplicate_images.is_empty() {
        return Err(parse_error(
            FORMAT,
            path,
            format!(
                "duplicate image ids: {}; their annotations could not be told apart",
                duplicate_images.join(", ")
            ),
        ));
    }
    let annotations =
        annotations.ok_or_else(|| parse_error(FORMAT, path, "annotations must be a list"))?;
    let corner = match ctx.options.coco_origin {
        CocoOrigin::Corner => true,
        CocoOrigin::Centre => false,
        CocoOrigin::Auto => match doc
            .get("info")
            .and_then(|info| info.get("stemmark_keypoint_origin"))
            .and_then(Value::as_str)
        {
            Some(ORIGIN_CORNER) => true,
            Some(ORIGIN_CENTRE) => false,
            _ => annotations.iter().any(|a| {
                a.get().contains("occluded")
                    && serde_json::from_str::<Value>(a.get())
                        .is_ok_and(|a| a.pointer("/attributes/occluded").is_some())
            }),
        },
    };
    let shift = if corner { 0.0 } else { 0.5 };
    let mut ids: HashMap<usize, PlantIds> = HashMap::new();
    for (i, raw) in annotations.into_iter().enumerate() {
        let a: Value = serde_json::from_str(raw.get()).map_err(|e| parse_error(FORMAT, path, e))?;
        let a = &a;
        let label = a
            .get("category_id")
            .and_then(Value::as_u64)
            .and_then(|c| categories.get(&c))
            .map(|c| c.name.clone())
            .unwrap_or_default();
        let frame_index = a
            .get("image_id")
            .and_then(Value::as_u64)
            .and_then(|id| frame_of_image.get(&id))
            .copied();
        let result = match frame_index.and_then(|k| frames.get(k).map(|f| (k, f.annotation.image)))
        {
            None => Err(parse_error(
                FORMAT,
                path,
                format!("annotations[{i}]: no image with its image_id"),
            )),
            Some((k, image)) => annotation_plant(
                a,
                i,
                &categories,
                image,
                shift,
                path,
                ctx,
                ids.entry(k).or_default(),
            )
            .map(|plant| (k, plant)),
        };
        match result {
            Ok((k, plant)) => {
                if let Some(entry) = frames.get_mut(k) {
                    entry.annotation.plants.push(plant);
                    entry.origins.push(ShapeOrigin {
                        index: i,
                        label: label.clone(),
                    });
                }
            }
            Err(error) => {
                ctx.leave_out(path, Some(i), &label, error)?;
                if let Some(entry) = frame_index.and_then(|k| frames.get_mut(k)) {
                    entry.left_out += 1;
                }
            }
        }
    }
    let sequence = sequence
        .map(str::to_owned)
        .or_else(|| {
            doc.get("info")
                .and_then(|info| info.get("stemmark_sequence"))
                .and_then(Value::as_str)
                .map(str::to_owned)
        })
        .unwrap_or_else(|| fallback.to_owned());
    Ok(SequenceAnnotations { sequence, frames })
}

/// The plant of annotation `i`, or why it cannot be one.
#[allow(clippy::too_many_arguments)] // One call site; a struct would only rename them.
fn annotation_plant(
    a: &Value,
    i: usize,
    categories: &HashMap<u64, Category>,
    image: ImageSize,
    shift: f64,
    path: &Path,
    ctx: &mut ReadContext<'_>,
    ids: &mut PlantIds,
) -> Result<Plant, InteropError> {
    let where_ = || format!("annotations[{i}]");
    let category_id = a.get("category_id").and_then(Value::as_u64);
    let Some(category) = category_id.and_then(|c| categories.get(&c)) else {
        return Err(parse_error(
            FORMAT,
            path,
            format!("{}: no category with its category_id", where_()),
        ));
    };
    let segmentation = a.get("segmentation").filter(|s| !s.is_null());
    let has_polygon = segmentation
        .and_then(Value::as_array)
        .is_some_and(|s| !s.is_empty());
    let geometry = if has_polygon || segmentation.is_some_and(Value::is_object) {
        GeometryKind::Polygon
    } else {
        GeometryKind::Point
    };
    if geometry == GeometryKind::Point && category.sep_keypoint.is_none() {
        return Err(parse_error(
            FORMAT,
            path,
            format!(
                "{}: category {} (id {}) has {} keypoints and none is named \"sep\"; stemmark \
                 imports one keypoint per plant",
                where_(),
                category.name,
                category.id,
                category.keypoints
            ),
        ));
    }
    let class = ctx.class_for(&category.name, geometry, path)?;
    let name = class.name.clone();
    let attributes = a.get("attributes");
    let id = ids.take(
        attributes
            .and_then(|at| at.get("plant_id"))
            .and_then(Value::as_u64),
    );
    let mut plant = match class.geometry {
        GeometryKind::Point => {
            let k = category.sep_keypoint.unwrap_or(0);
            let kp = a.get("keypoints").and_then(Value::as_array);
            let at = |j: usize| num(kp.and_then(|kp| kp.get(3 * k + j)));
            let (Some(x), Some(y)) = (at(0), at(1)) else {
                return Err(parse_error(
                    FORMAT,
                    path,
                    format!("{}: a point class needs keypoints [x, y, v]", where_()),
                ));
            };
            if at(2) == Some(0.0) {
                return Err(parse_error(
                    FORMAT,
                    path,
                    format!("{}: the keypoint is not labelled (visibility 0)", where_()),
                ));
            }
            // Within half a pixel outside the image, a point is on the border under the other
            // origin convention: put it on the border rather than refuse it.
            let clamp = |v: f64, max: u32| {
                let max = f64::from(max);
                if (-0.5..0.0).contains(&v) {
                    0.0
                } else if v > max && v <= max + 0.5 {
                    max
                } else {
                    v
                }
            };
            Plant::point(
                id,
                &name,
                Point::new(
                    clamp(x + shift, image.width),
                    clamp(y + shift, image.height),
                ),
            )
        }
        GeometryKind::Polygon => {
            let Some(seg) = segmentation else {
                return Err(parse_error(
                    FORMAT,
                    path,
                    format!("{}: a polygon class needs a segmentation", where_()),
                ));
            };
            let Some(rings) = seg.as_array() else {
                return Err(InteropError::UnsupportedShape {
                    format: FORMAT,
                    shape: "RLE segmentation".to_owned(),
                    label: name,
                    supported: "polygon segmentations and keypoints",
                    path: path.to_owned(),
                });
            };
            if rings.is_empty() {
                return Err(parse_error(
                    FORMAT,
                    path,
                    format!("{}: the segmentation is empty ([])", where_()),
                ));
            }
            let mut best: Option<(f64, Vec<[f64; 2]>)> = None;
            for ring in rings {
                let coords: Option<Vec<f64>> = ring
                    .as_array()
                    .and_then(|r| r.iter().map(Value::as_f64).collect());
                let Some(coords) = coords.filter(|c| c.len() % 2 == 0) else {
                    return Err(parse_error(
                        FORMAT,
                        path,
                        format!("{}: a segmentation is [x1, y1, x2, y2, ...]", where_()),
                    ));
                };
                ctx.check_vertex_count(coords.len() / 2, path)?;
                let poly: Vec<[f64; 2]> = coords
                    .chunks_exact(2)
                    .filter_map(|c| Some([*c.first()?, *c.get(1)?]))
                    .collect();
                let area = crate::geometry::polygon_sep_of(&poly).map_or(-1.0, |s| s.area_px2);
                if best.as_ref().is_none_or(|(a, _)| area > *a) {
                    best = Some((area, poly));
                }
            }
            let Some((_, poly)) = best else {
                return Err(parse_error(
                    FORMAT,
                    path,
                    format!("{}: the segmentation is empty ([])", where_()),
                ));
            };
            if rings.len() > 1 {
                ctx.note(
                    path,
                    Some(i),
                    &name,
                    format!(
                        "the segmentation has {} rings: the one of largest area is imported",
                        rings.len()
                    ),
                );
            }
            polygon_plant(id, &name, poly)
        }
    };
    // CVAT's and datumaro's `occluded`: the point is hidden in the image, so not certain.
    let flag = |key: &str| {
        attributes
            .and_then(|at| at.get(key))
            .and_then(Value::as_bool)
            .unwrap_or(false)
    };
    plant.uncertain = flag("uncertain") || flag("occluded");
    plant.note = attributes
        .and_then(|at| at.get("note"))
        .and_then(Value::as_str)
        .filter(|n| !n.is_empty())
        .map(str::to_owned);
    Ok(plant)
}
