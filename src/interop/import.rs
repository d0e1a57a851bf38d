//! Import: annotations read from other tools' files matched to the dataset's frames, checked,
//! and saved (strictly, or leaving out and listing what cannot be taken).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::{
    ImportOptions, InteropError, InteropFormat, ReadContext, SequenceAnnotations, ShapeNote,
    ShapeOrigin, parse_error, read_annotations_with,
};
use crate::dataset::{
    Dataset, DatasetMeta, FrameAnnotation, ImageSize, Sequence, check_annotation,
    save_annotation_taken,
};

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ImportSummary {
    pub frames: usize,
    pub plants: usize,
}

/// One imported frame, checked and ready to be saved.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedFrame {
    pub sequence: String,
    pub frame: String,
    /// The frame's annotation file (it may not exist yet).
    pub path: PathBuf,
    pub annotation: FrameAnnotation,
    pub image: ImageSize,
}

/// Matches imported annotations to `dataset`'s frames (by sequence id and image file stem, or by
/// the name a frame's image had when it was added, `IMG_0001_rgb.tif`) and checks each (classes,
/// polygons, SEPs inside the image, the image size equal to the frame's), strictly: the first
/// problem is an error. Writes nothing; `source` is named in the messages.
pub fn prepare_import(
    dataset: &Dataset,
    sequences: &[SequenceAnnotations],
    source: &Path,
) -> Result<Vec<PreparedFrame>, InteropError> {
    let options = ImportOptions {
        strict: true,
        ..ImportOptions::default()
    };
    let sequences = sequences.to_vec();
    Ok(prepare_import_with(dataset, &dataset.meta, sequences, source, &options)?.frames)
}

/// What [`prepare_import_with`] made of the annotations read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Prepared {
    pub frames: Vec<PreparedFrame>,
    pub left_out: Vec<ShapeNote>,
    pub notes: Vec<ShapeNote>,
}

/// Frames of a sequence by the file names their images had when added (`sequence.json`'s
/// `source_images`), and by those names' stems.
fn frames_by_source_name(seq: &Sequence) -> HashMap<String, String> {
    let mut names = HashMap::new();
    let Some(map) = seq
        .meta
        .extra
        .get(crate::ingest::SOURCE_IMAGES_KEY)
        .and_then(serde_json::Value::as_object)
    else {
        return names;
    };
    for (frame, files) in map {
        for file in files
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|f| f.as_str())
        {
            names.insert(file.to_owned(), frame.clone());
            if let Some(stem) = Path::new(file).file_stem() {
                names.insert(stem.to_string_lossy().into_owned(), frame.clone());
            }
        }
    }
    names
}

/// [`prepare_import`] with options: unless strict, a frame naming no frame of the dataset, a
/// frame of another size, and each plant that fails the checks are left out and listed; with
/// `repair_polygons` a self-intersecting polygon is replaced by its largest simple loop.
/// `meta` is the dataset's description with any classes the read added.
pub fn prepare_import_with(
    dataset: &Dataset,
    meta: &DatasetMeta,
    sequences: Vec<SequenceAnnotations>,
    source: &Path,
    options: &ImportOptions,
) -> Result<Prepared, InteropError> {
    let mut ctx = ReadContext::new(options, meta);
    let known_seqs = dataset.sequence_ids();
    let mut out = Prepared::default();
    let mut seen: HashMap<(String, String), usize> = HashMap::new();
    for seq_ann in sequences {
        let Some(seq) = dataset.sequence(&seq_ann.sequence) else {
            let unknown = |path: &Path| InteropError::UnknownSequence {
                sequence: seq_ann.sequence.clone(),
                known: known_seqs.clone(),
                path: path.to_owned(),
            };
            for entry in &seq_ann.frames {
                ctx.leave_out(&entry.source, None, "", unknown(&entry.source))?;
            }
            if seq_ann.frames.is_empty() {
                ctx.leave_out(source, None, "", unknown(source))?;
            }
            continue;
        };
        let by_source = frames_by_source_name(seq);
        for entry in seq_ann.frames {
            let frame = seq.frame(&entry.frame).or_else(|| {
                by_source
                    .get(&entry.image_file)
                    .or_else(|| by_source.get(&entry.frame))
                    .and_then(|name| seq.frame(name))
            });
            let Some(frame) = frame else {
                let error = InteropError::UnknownFrame {
                    sequence: seq.id().to_owned(),
                    frame: entry.frame.clone(),
                    image: entry.image_file.clone(),
                    path: entry.source.clone(),
                };
                ctx.leave_out(&entry.source, None, "", error)?;
                continue;
            };
            let image = match crate::dataset::frame_image::read_png_size(&frame.rgb, "RGB image") {
                Ok(image) => image,
                Err(error) => {
                    ctx.leave_out(&entry.source, None, "", error.into())?;
                    continue;
                }
            };
            let key = (seq.id().to_owned(), frame.name.clone());
            if let Some(&earlier) = seen.get(&key) {
                let plants = out
                    .frames
                    .get(earlier)
                    .map_or(0, |f: &PreparedFrame| f.annotation.plants.len());
                let error = parse_error(
                    "import",
                    source,
                    format!(
                        "frame {}/{} is annotated twice (image {:?}; the first had {plants} plants)",
                        seq.id(),
                        frame.name,
                        entry.image_file,
                    ),
                );
                ctx.leave_out(&entry.source, None, "", error)?;
                continue;
            }
            if entry.annotation.plants.is_empty() && entry.left_out > 0 {
                // Every shape of the frame was left out while reading: saving it would mark a
                // frame with plants as annotated without any.
                continue;
            }
            // Taken, not copied: a frame can hold hundreds of thousands of plants.
            let mut ann = entry.annotation;
            let mut origins = entry.origins;
            if options.repair_polygons {
                repair_polygons(&mut ann, &origins, &entry.source, &mut ctx);
            }
            let frame_id = format!("{}/{}", seq.id(), frame.name);
            let violations = check_annotation(&mut ann, Some(meta), Some(image));
            if !violations.is_empty() {
                let invalid = InteropError::Invalid {
                    frame: frame_id.clone(),
                    path: entry.source.clone(),
                    violations: violations.clone(),
                };
                if options.strict {
                    return Err(invalid);
                }
                let mut bad_plants: Vec<(usize, Vec<String>)> = Vec::new();
                let mut whole_frame = false;
                for v in &violations {
                    let plant = v
                        .pointer
                        .strip_prefix("/plants/")
                        .and_then(|rest| rest.split('/').next())
                        .and_then(|i| i.parse::<usize>().ok());
                    match plant {
                        Some(i) => match bad_plants.iter_mut().find(|(k, _)| *k == i) {
                            Some((_, reasons)) => reasons.push(v.message.clone()),
                            None => bad_plants.push((i, vec![v.message.clone()])),
                        },
                        None => whole_frame = true,
                    }
                }
                if whole_frame {
                    ctx.leave_out(&entry.source, None, "", invalid)?;
                    continue;
                }
                bad_plants.sort_by_key(|(i, _)| std::cmp::Reverse(*i));
                let mut notes = Vec::new();
                for (i, reasons) in &bad_plants {
                    if *i < ann.plants.len() {
                        ann.plants.remove(*i);
                    }
                    let origin = if *i < origins.len() {
                        origins.remove(*i)
                    } else {
                        ShapeOrigin::default()
                    };
                    notes.push(ShapeNote {
                        source: entry.source.clone(),
                        shape: Some(origin.index),
                        label: origin.label,
                        reason: format!("frame {frame_id}: {}", reasons.join("; ")),
                    });
                }
                notes.reverse();
                ctx.left_out.extend(notes);
                if ann.plants.is_empty() {
                    // Every shape of the frame was left out: importing it empty would mark a
                    // frame with plants as done without any.
                    continue;
                }
                let again = check_annotation(&mut ann, Some(meta), Some(image));
                if !again.is_empty() {
                    ctx.leave_out(
                        &entry.source,
                        None,
                        "",
                        InteropError::Invalid {
                            frame: frame_id,
                            path: entry.source.clone(),
                            violations: again,
                        },
                    )?;
                    continue;
                }
            }
            seen.insert(key, out.frames.len());
            out.frames.push(PreparedFrame {
                sequence: seq.id().to_owned(),
                frame: frame.name.clone(),
                path: frame.annotation.clone(),
                annotation: ann,
                image,
            });
        }
    }
    out.left_out = ctx.left_out;
    out.notes = ctx.notes;
    Ok(out)
}

/// Replaces each self-intersecting polygon of `ann` by its largest simple loop, noting it.
fn repair_polygons(
    ann: &mut FrameAnnotation,
    origins: &[ShapeOrigin],
    source: &Path,
    ctx: &mut ReadContext<'_>,
) {
    for (i, plant) in ann.plants.iter_mut().enumerate() {
        let Some(ring) = &plant.polygon else { continue };
        let Err(crate::geometry::PolygonError::SelfIntersecting { .. }) =
            crate::geometry::polygon_sep_of(ring)
        else {
            continue;
        };
        let Some(repaired) = crate::geometry::largest_simple_loop(ring) else {
            continue;
        };
        let origin = origins.get(i).cloned().unwrap_or_default();
        ctx.note(
            source,
            Some(origin.index),
            &origin.label,
            format!(
                "the self-intersecting polygon of {} vertices is replaced by its largest simple \
                 loop ({} vertices)",
                ring.len(),
                repaired.len()
            ),
        );
        plant.polygon = Some(repaired);
    }
}

/// Saves imported annotations into `dataset`'s frames ([`prepare_import`] checks them first);
/// frames that already have an annotation file are refused unless `overwrite`. Nothing is
/// written unless everything passes.
pub fn import_into(
    dataset: &Dataset,
    sequences: &[SequenceAnnotations],
    overwrite: bool,
    source: &Path,
) -> Result<ImportSummary, InteropError> {
    let todo = prepare_import(dataset, sequences, source)?;
    save_prepared(&dataset.meta, todo, overwrite)
}

/// What an import did and what it left out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    pub summary: ImportSummary,
    pub left_out: Vec<ShapeNote>,
    pub notes: Vec<ShapeNote>,
    pub added_classes: Vec<String>,
}

impl ImportReport {
    /// 0: everything imported; 1: some left out (and listed); 2: nothing imported.
    pub fn exit_code(&self) -> u8 {
        if self.summary.frames == 0 {
            2
        } else if self.left_out.is_empty() {
            0
        } else {
            1
        }
    }
}

/// Reads `input` and imports what can be imported into `dataset` (see [`read_annotations_with`]
/// and [`prepare_import_with`]); with `add_classes`, new classes are saved to `dataset.json`
/// first. Frames that already have an annotation file are refused unless `overwrite`; a strict
/// import writes nothing unless everything passes.
pub fn import_with(
    dataset: &Dataset,
    format: InteropFormat,
    input: &Path,
    sequence: Option<&str>,
    overwrite: bool,
    options: &ImportOptions,
) -> Result<ImportReport, InteropError> {
    let read = read_annotations_with(format, input, sequence, &dataset.meta, options)?;
    let prepared = prepare_import_with(dataset, &read.meta, read.sequences, input, options)?;
    let mut left_out = read.left_out;
    left_out.extend(prepared.left_out);
    let mut notes = read.notes;
    notes.extend(prepared.notes);
    let used: std::collections::HashSet<&str> = prepared
        .frames
        .iter()
        .flat_map(|f| f.annotation.plants.iter().map(|p| p.class.as_str()))
        .collect();
    let mut meta = dataset.meta.clone();
    let mut added = Vec::new();
    for name in &read.added_classes {
        if used.contains(name.as_str())
            && let Some(class) = read.meta.class(name)
        {
            meta.classes.push(class.clone());
            added.push(name.clone());
        }
    }
    if !prepared.frames.is_empty() {
        check_overwrite(&prepared.frames, overwrite)?;
        if !added.is_empty() {
            crate::dataset::save_dataset_meta(&dataset.root, &meta)?;
        }
    }
    let summary = save_prepared(&meta, prepared.frames, overwrite)?;
    Ok(ImportReport {
        summary,
        left_out,
        notes,
        added_classes: added,
    })
}

fn check_overwrite(todo: &[PreparedFrame], overwrite: bool) -> Result<(), InteropError> {
    let existing: Vec<&PathBuf> = todo
        .iter()
        .map(|f| &f.path)
        .filter(|p| p.exists())
        .collect();
    if !overwrite && let Some(first) = existing.first() {
        return Err(InteropError::WouldOverwrite {
            count: existing.len(),
            first: (*first).clone(),
        });
    }
    Ok(())
}

fn save_prepared(
    meta: &DatasetMeta,
    todo: Vec<PreparedFrame>,
    overwrite: bool,
) -> Result<ImportSummary, InteropError> {
    check_overwrite(&todo, overwrite)?;
    let mut summary = ImportSummary::default();
    for f in todo {
        summary.frames += 1;
        summary.plants += f.annotation.plants.len();
        save_annotation_taken(&f.path, f.annotation, Some(meta), Some(f.image))?;
    }
    Ok(summary)
}
