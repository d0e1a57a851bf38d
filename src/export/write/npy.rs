//! The `.npy` writer: a frame's augmented samples (input, ground truth, mask) and their
//! manifest lines.

use super::*;

pub(super) fn export_frame_npy(
    ctx: &Context,
    frame_index: usize,
    split: Split,
    pf: &PlannedFrame,
) -> Result<(), ExportError> {
    let params = &ctx.plan.options.augment;
    let size = pf.annotation.image;
    let specs = sample_specs(
        params,
        &pf.sequence,
        &pf.frame.name,
        size.width,
        size.height,
    );
    let ids: Vec<String> = specs
        .iter()
        .map(|s| s.sample_id(&pf.sequence, &pf.frame.name))
        .collect();
    let todo = ids
        .iter()
        .filter(|id| !ctx.done_ids.contains_key(*id))
        .count();
    for _ in 0..specs.len() - todo {
        ctx.tick();
    }
    if todo == 0 || ctx.cancelled() {
        return Ok(());
    }
    let image = load_frame_image(&pf.frame)?;
    let stacked = downsample_stack(&image, params.downsample);
    let certain = pf.annotation.certain_seps();
    let split_dir = ctx.out.join(split.name());
    let per_frame = ctx.plan.samples_per_frame();
    for (spec, id) in specs.iter().zip(&ids) {
        if ctx.done_ids.contains_key(id) {
            continue;
        }
        if ctx.cancelled() {
            return Ok(());
        }
        let sample = render_sample(&stacked, spec, &certain, params).map_err(|source| {
            ExportError::GroundTruth {
                sample: id.clone(),
                source,
            }
        })?;
        let side = sample.size;
        let input_path = split_dir.join(format!("{id}.input.npy"));
        let input_bytes = match ctx.plan.options.dtype {
            InputDtype::Uint8 => {
                let values: Vec<u8> = sample.input.iter().map(|&v| to_u8(v)).collect();
                npy_bytes(
                    ArrayView3::from_shape((4, side, side), &values[..]),
                    &input_path,
                )?
            }
            InputDtype::Float32 => npy_bytes(
                ArrayView3::from_shape((4, side, side), &sample.input[..]),
                &input_path,
            )?,
        };
        let input_len = ctx.write_file(&input_path, &input_bytes)?;
        drop(input_bytes);
        let gt_path = split_dir.join(format!("{id}.gt.npy"));
        let gt_len = ctx.write_file(&gt_path, &npy_bytes(Ok(sample.gt.view()), &gt_path)?)?;
        let mask_path = split_dir.join(format!("{id}.mask.npy"));
        let valid = sample.mask.iter().filter(|&&m| m == 1).count();
        let mask_bytes = npy_bytes(
            ArrayView2::from_shape((side, side), &sample.mask[..]),
            &mask_path,
        )?;
        let mask_len = ctx.write_file(&mask_path, &mask_bytes)?;
        let rel = |suffix: &str| format!("{}/{id}.{suffix}.npy", split.name());
        let files = BTreeMap::from([
            ("input".to_owned(), rel("input")),
            ("gt".to_owned(), rel("gt")),
            ("mask".to_owned(), rel("mask")),
        ]);
        let mut line = manifest_line(
            id,
            split,
            pf,
            spec,
            files,
            params,
            valid as f64 / (side * side).max(1) as f64,
        );
        line.file_bytes = BTreeMap::from([
            ("input".to_owned(), input_len),
            ("gt".to_owned(), gt_len),
            ("mask".to_owned(), mask_len),
        ]);
        ctx.record(frame_index * per_frame + spec.index, &line)?;
    }
    Ok(())
}

/// The manifest line of one sample: its SEPs sorted into inside, context, outer context and
/// uncertain by their distance to the sample's square [0, S]².
pub(super) fn manifest_line(
    id: &str,
    split: Split,
    pf: &PlannedFrame,
    spec: &SampleSpec,
    files: BTreeMap<String, String>,
    params: &AugmentParams,
    valid_fraction: f64,
) -> ManifestLine {
    let side = f64::from(params.crop_size);
    let mut line = ManifestLine {
        id: id.to_owned(),
        split,
        sequence: pf.sequence.clone(),
        frame: pf.frame.name.clone(),
        files,
        file_bytes: BTreeMap::new(),
        annotation_crc: annotation_crc(&pf.annotation),
        size: [params.crop_size, params.crop_size],
        rotation_deg: spec.angle_deg,
        mirrored: spec.mirrored,
        crop: spec.crop,
        transform: spec.transform.matrix,
        seps: Vec::new(),
        context_seps: Vec::new(),
        outer_context_seps: Vec::new(),
        uncertain_seps: Vec::new(),
        valid_fraction,
    };
    let context = CONTEXT_SIGMAS * params.sigma_px;
    let reach = CUTOFF_SIGMAS * params.sigma_px;
    for plant in &pf.annotation.plants {
        let s = spec.transform.apply(plant.sep_point());
        let dx = (-s.x).max(s.x - side).max(0.0);
        let dy = (-s.y).max(s.y - side).max(0.0);
        let distance = dx.hypot(dy);
        let sep = ManifestSep {
            x: s.x,
            y: s.y,
            class: plant.class.clone(),
            plant_id: plant.id,
        };
        let list = if plant.uncertain {
            (distance <= context).then_some(&mut line.uncertain_seps)
        } else if distance == 0.0 {
            Some(&mut line.seps)
        } else if distance <= context {
            Some(&mut line.context_seps)
        } else if distance <= reach {
            Some(&mut line.outer_context_seps)
        } else {
            None
        };
        if let Some(list) = list {
            list.push(sep);
        }
    }
    line
}

pub(super) fn npy_bytes<A, D>(
    array: Result<ndarray::ArrayView<'_, A, D>, ndarray::ShapeError>,
    path: &Path,
) -> Result<Vec<u8>, ExportError>
where
    A: ndarray_npy::WritableElement,
    D: ndarray::Dimension,
{
    let encode = |message: String| ExportError::Encode {
        what: "a .npy array",
        message,
        path: path.to_owned(),
    };
    let array = array.map_err(|e| encode(e.to_string()))?;
    let mut bytes = Vec::with_capacity(array.len() * std::mem::size_of::<A>() + 128);
    array
        .write_npy(&mut bytes)
        .map_err(|e| encode(e.to_string()))?;
    Ok(bytes)
}
