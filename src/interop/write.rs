//! Export: the dataset's annotations (from its files or from memory) written as LabelMe, COCO or
//! CVAT files.

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use super::{FrameEntry, InteropError, InteropFormat, SequenceAnnotations, coco, cvat, labelme};
use crate::dataset::{Dataset, DatasetMeta, Frame, FrameAnnotation, Sequence};

/// Every sequence of the dataset with all its frames' annotations (frames without an
/// annotation file are unlabelled and included).
pub fn collect(dataset: &Dataset) -> Result<Vec<SequenceAnnotations>, InteropError> {
    collect_with(dataset, &|seq, frame| {
        dataset.load_annotation(seq, frame).map_err(Into::into)
    })
}

/// [`collect`] with the annotations from `load` (the workbench's, in memory).
pub fn collect_with(
    dataset: &Dataset,
    load: &dyn Fn(&Sequence, &Frame) -> Result<FrameAnnotation, InteropError>,
) -> Result<Vec<SequenceAnnotations>, InteropError> {
    let mut out = Vec::new();
    for seq in &dataset.sequences {
        let mut frames = Vec::new();
        for frame in &seq.frames {
            let annotation = load(seq, frame)?;
            let image_file = frame
                .rgb
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("{}.png", frame.name));
            frames.push(FrameEntry {
                frame: frame.name.clone(),
                image_file,
                annotation,
                source: frame.annotation.clone(),
                origins: Vec::new(),
                image_path: Some(frame.rgb.clone()),
                left_out: 0,
            });
        }
        out.push(SequenceAnnotations {
            sequence: seq.id().to_owned(),
            frames,
        });
    }
    Ok(out)
}

/// Writes the dataset's annotations in `format` into `out` (which must be new or empty):
/// LabelMe `out/<sequence>/<frame>.json`, COCO `out/<sequence>.json`, CVAT `out/<sequence>.xml`.
/// Returns the files written.
pub fn export_dataset(
    dataset: &Dataset,
    format: InteropFormat,
    out: &Path,
    coco_origin: coco::CocoOrigin,
) -> Result<Vec<PathBuf>, InteropError> {
    if out.exists()
        && std::fs::read_dir(out)
            .map_err(|source| InteropError::Read {
                path: out.to_owned(),
                source,
            })?
            .next()
            .is_some()
    {
        return Err(InteropError::OutputNotEmpty {
            path: out.to_owned(),
        });
    }
    let sequences = collect(dataset)?;
    write_sequences(&sequences, &dataset.meta, format, out, coco_origin)
}

/// Writes `sequences` in `format` into `out` (as [`export_dataset`] does; `out` is not checked
/// for other content here), COCO keypoints at `coco_origin` (`Auto` is `Centre`, see
/// [`coco::to_json`]). Returns the files written.
pub fn write_sequences(
    sequences: &[SequenceAnnotations],
    meta: &DatasetMeta,
    format: InteropFormat,
    out: &Path,
    coco_origin: coco::CocoOrigin,
) -> Result<Vec<PathBuf>, InteropError> {
    let mut files = Vec::new();
    for seq in sequences {
        match format {
            InteropFormat::Labelme => {
                for frame in &seq.frames {
                    let path = out
                        .join(&seq.sequence)
                        .join(format!("{}.json", frame.frame));
                    let image_path = frame
                        .image_path
                        .as_deref()
                        .and_then(|image| path.parent().map(|dir| relative_path(dir, image)))
                        .unwrap_or_else(|| frame.image_file.clone());
                    write_json(&path, &labelme::to_json(frame, &image_path))?;
                    files.push(path);
                }
            }
            InteropFormat::Coco => {
                let path = out.join(format!("{}.json", seq.sequence));
                write_json(&path, &coco::to_json(seq, meta, coco_origin))?;
                files.push(path);
            }
            InteropFormat::Cvat => {
                let path = out.join(format!("{}.xml", seq.sequence));
                write_streamed(&path, |file| cvat::write_xml(seq, meta, file))?;
                files.push(path);
            }
        }
    }
    Ok(files)
}

/// `target` relative to the folder `from`, with `/` separators (LabelMe resolves `imagePath`
/// against the JSON file's folder); absolute where the two share no root. Written by hand: a
/// dozen lines over `Path::components`.
fn relative_path(from: &Path, target: &Path) -> String {
    let (Ok(from), Ok(target)) = (std::path::absolute(from), std::path::absolute(target)) else {
        return target.to_string_lossy().into_owned();
    };
    let from: Vec<_> = from.components().collect();
    let to: Vec<_> = target.components().collect();
    let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
    if common == 0 {
        return target.to_string_lossy().into_owned();
    }
    let mut parts: Vec<String> = vec!["..".to_owned(); from.len() - common];
    parts.extend(
        to.iter()
            .skip(common)
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    parts.join("/")
}

/// Writes `value` as pretty JSON with a trailing newline, streamed into the file.
fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), InteropError> {
    write_streamed(path, |file| {
        crate::dataset::io::write_pretty_json(file, value)
    })
}

/// Writes the file atomically, its folder made, its content streamed by `fill`.
fn write_streamed(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<&mut std::fs::File>) -> std::io::Result<()>,
) -> Result<(), InteropError> {
    let err = |source| InteropError::Write {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(err)?;
    }
    crate::dataset::io::write_atomic_streamed(path, fill).map_err(err)
}
