//! CVAT for images 1.1 XML, one file per sequence (task): `<points>` and `<polygon>` shapes.
//!
//! Coordinates are CVAT's pixels, the origin at the top-left corner of the image, as ours, so
//! they are written and read unchanged (`points="x1,y1;x2,y2"`). We write full precision; note
//! that CVAT itself writes two decimals when it exports, so a file that went through CVAT keeps
//! SEPs to 0.005 px. The `uncertain` checkbox attribute, and `note` and `plant_id` text
//! attributes, are declared on every label in `<meta>`. CVAT has no frame status: we write ours as
//! a `stemmark_status` attribute of `<image>` and read it back; frames without one are done.
//! A "CVAT for video" file (`<track>` elements) is refused with a message saying to export the
//! task as CVAT for images.
//!
//! Reading is a small event loop over quick-xml rather than serde, so that an unsupported shape
//! (`<box>`, `<polyline>`, `<ellipse>`, `<mask>`, `<skeleton>`, `<cuboid>`, `<tag>`) is a clear
//! error naming the shape.

use std::path::Path;

use quick_xml::Reader;
use quick_xml::escape::escape;
use quick_xml::events::{BytesStart, Event};

use crate::dataset::{DatasetMeta, FrameAnnotation, GeometryKind, ImageSize, Plant};
use crate::geometry::Point;
use crate::interop::{
    FrameEntry, InteropError, PlantIds, ReadContext, SequenceAnnotations, ShapeOrigin, parse_error,
    polygon_plant, status_from_name, status_name,
};

pub(super) const FORMAT: &str = "CVAT 1.1 XML";
const UNSUPPORTED: [&str; 7] = [
    "box", "polyline", "ellipse", "mask", "skeleton", "cuboid", "tag",
];

/// Writes one sequence as a CVAT for images 1.1 document into `x` (a buffered file: the document
/// is never whole in memory); the task is named after the sequence.
pub fn write_xml(
    seq: &SequenceAnnotations,
    meta: &DatasetMeta,
    x: &mut impl std::io::Write,
) -> std::io::Result<()> {
    x.write_all(
        b"<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n  <meta>\n    <task>\n",
    )?;
    writeln!(x, "      <name>{}</name>", escape(seq.sequence.as_str()))?;
    writeln!(
        x,
        "      <size>{}</size>\n      <mode>annotation</mode>\n      <labels>",
        seq.frames.len()
    )?;
    for class in &meta.classes {
        let kind = match class.geometry {
            GeometryKind::Point => "points",
            GeometryKind::Polygon => "polygon",
        };
        writeln!(
            x,
            "        <label>\n          <name>{}</name>",
            escape(class.name.as_str())
        )?;
        if let Some(color) = &class.color {
            writeln!(x, "          <color>{}</color>", escape(color.as_str()))?;
        }
        writeln!(x, "          <type>{kind}</type>\n          <attributes>")?;
        x.write_all(b"            <attribute>\n              <name>uncertain</name>\n              <mutable>False</mutable>\n              <input_type>checkbox</input_type>\n              <default_value>false</default_value>\n              <values>false\ntrue</values>\n            </attribute>\n")?;
        for name in ["note", "plant_id"] {
            writeln!(
                x,
                "            <attribute>\n              <name>{name}</name>\n              <mutable>False</mutable>\n              <input_type>text</input_type>\n              <default_value></default_value>\n              <values></values>\n            </attribute>"
            )?;
        }
        x.write_all(b"          </attributes>\n        </label>\n")?;
    }
    x.write_all(b"      </labels>\n    </task>\n  </meta>\n")?;
    for (frame, id) in seq.frames.iter().zip(0u64..) {
        let ann = &frame.annotation;
        writeln!(
            x,
            "  <image id=\"{id}\" name=\"{}\" width=\"{}\" height=\"{}\" stemmark_status=\"{}\">",
            escape(frame.image_file.as_str()),
            ann.image.width,
            ann.image.height,
            status_name(ann.status)
        )?;
        for plant in &ann.plants {
            let (tag, points) = match &plant.polygon {
                Some(poly) => (
                    "polygon",
                    poly.iter()
                        .map(|v| format!("{},{}", v[0], v[1]))
                        .collect::<Vec<_>>()
                        .join(";"),
                ),
                None => ("points", format!("{},{}", plant.sep[0], plant.sep[1])),
            };
            writeln!(
                x,
                "    <{tag} label=\"{}\" source=\"manual\" occluded=\"0\" points=\"{points}\" z_order=\"0\">",
                escape(plant.class.as_str())
            )?;
            writeln!(
                x,
                "      <attribute name=\"uncertain\">{}</attribute>",
                plant.uncertain
            )?;
            writeln!(
                x,
                "      <attribute name=\"plant_id\">{}</attribute>",
                plant.id
            )?;
            if let Some(note) = &plant.note {
                writeln!(
                    x,
                    "      <attribute name=\"note\">{}</attribute>",
                    escape(note.as_str())
                )?;
            }
            writeln!(x, "    </{tag}>")?;
        }
        x.write_all(b"  </image>\n")?;
    }
    x.write_all(b"</annotations>\n")
}

struct Shape {
    /// The shape's index among the file's shapes, for the report.
    index: usize,
    polygon: bool,
    label: String,
    /// The points, or why they cannot be read.
    points: Result<Vec<[f64; 2]>, String>,
    attributes: Vec<(String, String)>,
    /// CVAT's `occluded="1"`: the shape is hidden in the image; it comes in uncertain.
    occluded: bool,
}

fn attr(e: &BytesStart, key: &str, path: &Path) -> Result<Option<String>, InteropError> {
    for a in e.attributes() {
        let a = a.map_err(|err| parse_error(FORMAT, path, err))?;
        if a.key.as_ref() == key.as_bytes() {
            let v = a
                .normalized_value(quick_xml::XmlVersion::Implicit1_0)
                .map_err(|err| parse_error(FORMAT, path, err))?;
            return Ok(Some(v.into_owned()));
        }
    }
    Ok(None)
}

fn parse_points(text: &str, path: &Path) -> Result<Vec<[f64; 2]>, InteropError> {
    text.split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let mut it = p.split(',').map(|v| v.trim().parse::<f64>());
            match (it.next(), it.next(), it.next()) {
                (Some(Ok(x)), Some(Ok(y)), None) => Ok([x, y]),
                _ => Err(parse_error(
                    FORMAT,
                    path,
                    format!("bad points {text:?}: expected \"x1,y1;x2,y2\""),
                )),
            }
        })
        .collect()
}

/// Reads one CVAT for images 1.1 file. The sequence is `sequence`, else the task's name, else
/// `fallback`.
pub fn from_xml(
    text: &str,
    path: &Path,
    ctx: &mut ReadContext<'_>,
    sequence: Option<&str>,
    fallback: &str,
) -> Result<SequenceAnnotations, InteropError> {
    let mut shapes_seen = 0usize;
    let mut ids = PlantIds::default();
    let mut reader = Reader::from_str(text);
    reader.config_mut().trim_text(false);
    let mut frames: Vec<FrameEntry> = Vec::new();
    let mut stack: Vec<String> = Vec::new();
    let mut shape: Option<Shape> = None;
    let mut attribute: Option<(String, String)> = None;
    let mut task_name: Option<String> = None;
    let mut text_buf = String::new();
    loop {
        let event = reader
            .read_event()
            .map_err(|e| parse_error(FORMAT, path, e))?;
        let empty = matches!(event, Event::Empty(_));
        match event {
            Event::Start(e) | Event::Empty(e) => {
                let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
                let in_image = stack.last().is_some_and(|s| s == "image");
                match name.as_str() {
                    "image" => {
                        let get = |k: &str| attr(&e, k, path);
                        let dim = |v: Option<String>| {
                            v.and_then(|v| v.parse::<u32>().ok()).filter(|&v| v > 0)
                        };
                        let (Some(file), Some(width), Some(height)) =
                            (get("name")?, dim(get("width")?), dim(get("height")?))
                        else {
                            return Err(parse_error(
                                FORMAT,
                                path,
                                "an <image> needs name, width and height",
                            ));
                        };
                        let image_file =
                            file.rsplit(['/', '\\']).next().unwrap_or(&file).to_owned();
                        let frame = Path::new(&image_file)
                            .file_stem()
                            .map(|s| s.to_string_lossy().into_owned())
                            .unwrap_or_default();
                        let mut annotation = FrameAnnotation::new(ImageSize { width, height });
                        annotation.status = status_from_name(get("stemmark_status")?.as_deref());
                        ids = PlantIds::default();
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
                    "track" => {
                        return Err(parse_error(
                            FORMAT,
                            path,
                            "this is a \"CVAT for video\" file (<track> elements), which \
                             stemmark does not import: export the task as \"CVAT for images 1.1\"",
                        ));
                    }
                    "points" | "polygon" if in_image => {
                        let label = attr(&e, "label", path)?.unwrap_or_default();
                        let points =
                            parse_points(&attr(&e, "points", path)?.unwrap_or_default(), path)
                                .map_err(|error| match error {
                                    InteropError::Parse { message, .. } => message,
                                    other => other.to_string(),
                                });
                        shape = Some(Shape {
                            index: shapes_seen,
                            polygon: name == "polygon",
                            label,
                            points,
                            attributes: Vec::new(),
                            occluded: attr(&e, "occluded", path)?
                                .is_some_and(|v| v.trim() == "1" || v.trim() == "true"),
                        });
                        shapes_seen += 1;
                    }
                    other if in_image && UNSUPPORTED.contains(&other) => {
                        let label = attr(&e, "label", path)?.unwrap_or_default();
                        let error = InteropError::UnsupportedShape {
                            format: FORMAT,
                            shape: other.to_owned(),
                            label: label.clone(),
                            supported: "points and polygon",
                            path: path.to_owned(),
                        };
                        ctx.leave_out(path, Some(shapes_seen), &label, error)?;
                        if let Some(entry) = frames.last_mut() {
                            entry.left_out += 1;
                        }
                        shapes_seen += 1;
                    }
                    "attribute" if shape.is_some() => {
                        attribute =
                            Some((attr(&e, "name", path)?.unwrap_or_default(), String::new()));
                    }
                    _ => {}
                }
                text_buf.clear();
                if empty {
                    finish(
                        &name,
                        &mut shape,
                        &mut attribute,
                        &mut frames,
                        ctx,
                        &mut ids,
                        path,
                    )?;
                } else {
                    stack.push(name);
                }
            }
            Event::Text(t) => {
                text_buf.push_str(&t.decode().map_err(|e| parse_error(FORMAT, path, e))?);
            }
            Event::GeneralRef(r) => {
                if let Some(c) = r
                    .resolve_char_ref()
                    .map_err(|e| parse_error(FORMAT, path, e))?
                {
                    text_buf.push(c);
                } else {
                    let name = r.decode().map_err(|e| parse_error(FORMAT, path, e))?;
                    text_buf.push_str(match name.as_ref() {
                        "amp" => "&",
                        "lt" => "<",
                        "gt" => ">",
                        "quot" => "\"",
                        "apos" => "'",
                        _ => {
                            return Err(parse_error(
                                FORMAT,
                                path,
                                format!("unknown entity &{name};"),
                            ));
                        }
                    });
                }
            }
            Event::End(_) => {
                let name = stack.pop().unwrap_or_default();
                if name == "attribute"
                    && let Some(a) = attribute.as_mut()
                {
                    a.1 = text_buf.clone();
                }
                if name == "name" && stack.last().is_some_and(|s| s == "task") {
                    task_name = Some(text_buf.trim().to_owned());
                }
                finish(
                    &name,
                    &mut shape,
                    &mut attribute,
                    &mut frames,
                    ctx,
                    &mut ids,
                    path,
                )?;
                text_buf.clear();
            }
            Event::Eof => {
                if let Some(open) = stack.last() {
                    return Err(parse_error(
                        FORMAT,
                        path,
                        format!("the file ends inside <{open}>: it is cut short"),
                    ));
                }
                break;
            }
            _ => {}
        }
    }
    let sequence = sequence
        .map(str::to_owned)
        .or(task_name)
        .unwrap_or_else(|| fallback.to_owned());
    Ok(SequenceAnnotations { sequence, frames })
}

/// Closes an attribute or a shape when its element ends.
fn finish(
    name: &str,
    shape: &mut Option<Shape>,
    attribute: &mut Option<(String, String)>,
    frames: &mut [FrameEntry],
    ctx: &mut ReadContext<'_>,
    ids: &mut PlantIds,
    path: &Path,
) -> Result<(), InteropError> {
    match name {
        "attribute" => {
            if let (Some(s), Some(a)) = (shape.as_mut(), attribute.take()) {
                s.attributes.push(a);
            }
        }
        "points" | "polygon" => {
            let Some(s) = shape.take() else {
                return Ok(());
            };
            let Some(entry) = frames.last_mut() else {
                return Ok(());
            };
            let (index, label) = (s.index, s.label.clone());
            match shape_plants(s, name, ctx, ids, path) {
                Ok(plants) => {
                    for plant in plants {
                        entry.annotation.plants.push(plant);
                        entry.origins.push(ShapeOrigin {
                            index,
                            label: label.clone(),
                        });
                    }
                }
                Err(error) => {
                    ctx.leave_out(path, Some(index), &label, error)?;
                    entry.left_out += 1;
                }
            }
        }
        _ => {}
    }
    Ok(())
}

/// The plants of one shape (a `<points>` shape may hold several points: one plant each).
fn shape_plants(
    s: Shape,
    name: &str,
    ctx: &mut ReadContext<'_>,
    ids: &mut PlantIds,
    path: &Path,
) -> Result<Vec<Plant>, InteropError> {
    let wanted = if s.polygon {
        GeometryKind::Polygon
    } else {
        GeometryKind::Point
    };
    let class = ctx.class_for(&s.label, wanted, path)?;
    let points = s
        .points
        .map_err(|message| parse_error(FORMAT, path, message))?;
    ctx.check_vertex_count(points.len(), path)?;
    if class.geometry != wanted {
        return Err(parse_error(
            FORMAT,
            path,
            format!(
                "class {} is annotated with a {name} shape; its geometry is {:?}",
                s.label, class.geometry
            ),
        ));
    }
    let value = |k: &str| {
        s.attributes
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.clone())
    };
    let mut plants = Vec::new();
    if s.polygon {
        let id = ids.take(value("plant_id").and_then(|v| v.trim().parse::<u64>().ok()));
        plants.push(polygon_plant(id, &class.name, points));
    } else {
        let first = value("plant_id").and_then(|v| v.trim().parse::<u64>().ok());
        for (k, p) in points.iter().enumerate() {
            let id = ids.take(if k == 0 { first } else { None });
            plants.push(Plant::point(id, &class.name, Point::new(p[0], p[1])));
        }
    }
    let uncertain =
        s.occluded || value("uncertain").is_some_and(|v| v.trim().eq_ignore_ascii_case("true"));
    let note = value("note").filter(|n| !n.is_empty());
    for plant in &mut plants {
        plant.uncertain = uncertain;
        plant.note = note.clone();
    }
    Ok(plants)
}
