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

/// The bytes of a frame's image as the layout's `.png` file: a PNG without an EXIF orientation
/// byte for byte; a JPEG, a TIFF or a turned PNG decoded upright (as the dataset reads it) and
/// encoded as a PNG of its bit depth, so no file holds other bytes than its name says.
fn png_bytes(source: &Path, what: &'static str) -> Result<Vec<u8>, ExportError> {
    const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    let bytes = std::fs::read(source).map_err(|source_err| ExportError::Read {
        path: source.to_owned(),
        source: source_err,
    })?;
    if bytes.starts_with(PNG_SIGNATURE) {
        let orientation = image::codecs::png::PngDecoder::new(std::io::Cursor::new(&bytes))
            .ok()
            .and_then(|mut decoder| image::ImageDecoder::orientation(&mut decoder).ok());
        if orientation.is_none_or(|o| o == image::metadata::Orientation::NoTransforms) {
            return Ok(bytes);
        }
    }
    let image = crate::dataset::frame_image::read_png(source, what)?;
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| ExportError::Encode {
            what: "a PNG of the frame's image",
            message: e.to_string(),
            path: source.to_owned(),
        })?;
    Ok(png)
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
    for (key, source, what) in [
        ("rgb", &pf.frame.rgb, "RGB image"),
        ("nir", &pf.frame.nir, "NIR image"),
    ] {
        let bytes = png_bytes(source, what)?;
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
