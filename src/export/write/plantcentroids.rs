//! The plantcentroids writer: a frame's source images copied byte for byte and its sparse label
//! image.

use super::*;

/// The folder name of a sequence in the plantcentroids layout: `A-W4` → `A_W4`.
pub(super) fn plantcentroids_folder(sequence: &str) -> String {
    sequence.replace('-', "_")
}

/// The plantcentroids label image of a frame: 255 at (⌊y⌋, ⌊x⌋) of every certain SEP (clamped
/// into the image: a SEP on the right or bottom border goes to the last pixel).
pub fn sparse_label(annotation: &FrameAnnotation) -> image::GrayImage {
    let (w, h) = (annotation.image.width, annotation.image.height);
    let mut label = image::GrayImage::new(w, h);
    for p in annotation.certain_seps() {
        let x = (p.x.floor().max(0.0) as u32).min(w.saturating_sub(1));
        let y = (p.y.floor().max(0.0) as u32).min(h.saturating_sub(1));
        if let Some(px) = label.get_pixel_mut_checked(x, y) {
            px.0 = [255];
        }
    }
    label
}

pub(super) fn export_frame_plantcentroids(
    ctx: &Context,
    frame_index: usize,
    split: Split,
    pf: &PlannedFrame,
) -> Result<(), ExportError> {
    let id = frame_id(pf);
    if ctx.done_ids.contains_key(&id) {
        ctx.tick();
        return Ok(());
    }
    if ctx.cancelled() {
        return Ok(());
    }
    let folder = format!("{}/{}", split.name(), plantcentroids_folder(&pf.sequence));
    let file = |sub: &str| format!("{folder}/{sub}/{}.png", pf.frame.name);
    let files = BTreeMap::from([
        ("rgb".to_owned(), file("rgb_undistorted")),
        ("nir".to_owned(), file("nir")),
        ("label".to_owned(), file("label_sparse")),
    ]);
    let mut file_bytes = BTreeMap::new();
    for (key, source) in [("rgb", &pf.frame.rgb), ("nir", &pf.frame.nir)] {
        let bytes = std::fs::read(source).map_err(|source_err| ExportError::Read {
            path: source.clone(),
            source: source_err,
        })?;
        if let Some(rel) = files.get(key) {
            file_bytes.insert(key.to_owned(), ctx.write_file(&ctx.out.join(rel), &bytes)?);
        }
    }
    let label_rel = files.get("label").cloned().unwrap_or_default();
    let label_path = ctx.out.join(&label_rel);
    let mut png = Vec::new();
    sparse_label(&pf.annotation)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| ExportError::Encode {
            what: "a label image",
            message: e.to_string(),
            path: label_path.clone(),
        })?;
    file_bytes.insert("label".to_owned(), ctx.write_file(&label_path, &png)?);
    let a = &pf.annotation;
    let mut line = ManifestLine {
        id: id.clone(),
        split,
        sequence: pf.sequence.clone(),
        frame: pf.frame.name.clone(),
        files,
        file_bytes,
        annotation_crc: annotation_crc(a),
        size: [a.image.width, a.image.height],
        rotation_deg: 0.0,
        mirrored: false,
        crop: 0,
        transform: Transform::IDENTITY.matrix,
        seps: Vec::new(),
        context_seps: Vec::new(),
        outer_context_seps: Vec::new(),
        uncertain_seps: Vec::new(),
        valid_fraction: 1.0,
    };
    for plant in &a.plants {
        let sep = ManifestSep {
            x: plant.sep[0],
            y: plant.sep[1],
            class: plant.class.clone(),
            plant_id: plant.id,
        };
        if plant.uncertain {
            line.uncertain_seps.push(sep);
        } else {
            line.seps.push(sep);
        }
    }
    ctx.record(frame_index, &line)
}
