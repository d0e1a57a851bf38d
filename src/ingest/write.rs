//! Writing a planned sequence: into a hidden folder of the dataset, renamed into `sequences/`
//! only once every frame, `sequence.json` and `poses.csv` are there.

use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageBuffer, Luma, Rgb};

use crate::dataset::{Dataset, SequenceMeta, parse_weeks, save_sequence_meta};
use crate::ingest::{
    ChannelRole, FrameInput, IngestError, PlannedFrame, SequencePlan, Transfer, probe,
};

/// What [`add_sequence`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AddedSequence {
    /// The new sequence's folder.
    pub dir: PathBuf,
    pub frames: usize,
    /// Files hard-linked, symbolically linked, copied, and written anew (split RGBN images).
    pub hard_links: usize,
    pub symlinks: usize,
    pub copies: usize,
    pub converted: usize,
}

impl AddedSequence {
    /// How the files came in, for a summary: each way that was used, with its count.
    pub fn transfers(&self) -> Vec<(usize, &'static str)> {
        [
            (self.hard_links, "hard-linked"),
            (self.symlinks, "symbolically linked"),
            (self.copies, "copied"),
            (self.converted, "split into RGB and NIR PNGs"),
        ]
        .into_iter()
        .filter(|&(n, _)| n > 0)
        .collect()
    }
}

/// The key of `sequence.json` that lists each frame's source file names, so that an import can
/// find a frame by the name the camera gave its image (`IMG_0001_rgb.tif`).
pub const SOURCE_IMAGES_KEY: &str = "source_images";

/// Writes `plan` into its dataset. The sequence appears whole or not at all: on any error the
/// hidden working folder is removed and the dataset is as it was.
pub fn add_sequence(plan: &SequencePlan) -> Result<AddedSequence, IngestError> {
    let sequences = plan.dataset.join("sequences");
    let created_sequences = !sequences.exists();
    let write_error = |path: &Path| {
        let path = path.to_owned();
        move |source| IngestError::Write { path, source }
    };
    std::fs::create_dir_all(&sequences).map_err(write_error(&sequences))?;
    let result = write_into(plan, &sequences);
    if result.is_err() && created_sequences {
        let _ = std::fs::remove_dir(&sequences);
    }
    result
}

fn write_into(plan: &SequencePlan, sequences: &Path) -> Result<AddedSequence, IngestError> {
    let write_error = |path: &Path| {
        let path = path.to_owned();
        move |source| IngestError::Write { path, source }
    };
    let work = tempfile::Builder::new()
        .prefix(".stemmark-add-")
        .tempdir_in(sequences)
        .map_err(write_error(sequences))?;
    let mut done = AddedSequence::default();
    for sub in ["rgb", "nir"] {
        let dir = work.path().join(sub);
        std::fs::create_dir_all(&dir).map_err(write_error(&dir))?;
    }
    let mut sources = serde_json::Map::new();
    for frame in &plan.frames {
        let names = write_frame(frame, work.path(), plan.request.transfer, &mut done)?;
        sources.insert(frame.name.clone(), serde_json::Value::from(names));
        done.frames += 1;
    }
    let mut meta = SequenceMeta {
        schema_version: crate::dataset::SCHEMA_VERSION,
        id: plan.request.id.clone(),
        weeks_after_germination: plan.request.weeks.or_else(|| parse_weeks(&plan.request.id)),
        date: plan.request.date.clone(),
        field: None,
        notes: None,
        extra: Default::default(),
    };
    meta.extra.insert(
        SOURCE_IMAGES_KEY.to_owned(),
        serde_json::Value::Object(sources),
    );
    save_sequence_meta(work.path(), &meta)?;
    if let Some(poses) = &plan.request.poses {
        let to = work.path().join(crate::dataset::POSES_FILE);
        std::fs::copy(poses, &to).map_err(|source| IngestError::Read {
            path: poses.clone(),
            source,
        })?;
    }
    let target = sequences.join(&plan.request.id);
    if target.exists() {
        return Err(IngestError::IdClash {
            id: plan.request.id.clone(),
            existing: plan.request.id.clone(),
            path: target,
        });
    }
    let work_path = work.keep();
    if let Err(source) = std::fs::rename(&work_path, &target) {
        let _ = std::fs::remove_dir_all(&work_path);
        return Err(IngestError::Write {
            path: target,
            source,
        });
    }
    // The dataset must open with the new sequence; if it does not, take the sequence out again.
    let check = Dataset::open(&plan.dataset)
        .map_err(IngestError::from)
        .and_then(|ds| {
            let frames = ds.sequence(&plan.request.id).map_or(0, |s| s.frames.len());
            if frames == plan.frames.len() {
                Ok(())
            } else {
                Err(IngestError::Refused {
                    message: format!(
                        "internal error: the new sequence opens with {frames} frames, not {}: {}",
                        plan.frames.len(),
                        target.display()
                    ),
                })
            }
        });
    if let Err(error) = check {
        let _ = std::fs::remove_dir_all(&target);
        return Err(error);
    }
    done.dir = target;
    Ok(done)
}

/// Puts one frame's images into `dir/rgb` and `dir/nir`; returns the source file names.
fn write_frame(
    frame: &PlannedFrame,
    dir: &Path,
    transfer: Transfer,
    done: &mut AddedSequence,
) -> Result<Vec<String>, IngestError> {
    let file_name = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    match &frame.input {
        FrameInput::Pair { rgb, nir } => {
            for (info, sub) in [(rgb, "rgb"), (nir, "nir")] {
                let ext = info
                    .path
                    .extension()
                    .map(|e| e.to_string_lossy().to_ascii_lowercase())
                    .unwrap_or_else(|| "png".to_owned());
                let to = dir.join(sub).join(format!("{}.{ext}", frame.name));
                transfer_file(&info.path, &to, transfer, done)?;
            }
            Ok(vec![file_name(&rgb.path), file_name(&nir.path)])
        }
        FrameInput::Combined { image, channels } => {
            split_combined(&image.path, channels, dir, &frame.name)?;
            done.converted += 1;
            Ok(vec![file_name(&image.path)])
        }
    }
}

fn transfer_file(
    from: &Path,
    to: &Path,
    transfer: Transfer,
    done: &mut AddedSequence,
) -> Result<(), IngestError> {
    if transfer != Transfer::Copy {
        // A camera folder may hold symbolic links (relative ones too): the link goes to the file
        // they name, never to the link itself, which would dangle once it sits in the dataset
        // (hard_link does not follow a symbolic link on Linux).
        let resolved = std::fs::canonicalize(from).map_err(|source| IngestError::Read {
            path: from.to_owned(),
            source,
        })?;
        let from = resolved.as_path();
        if std::fs::hard_link(from, to).is_ok() {
            done.hard_links += 1;
            return Ok(());
        }
        if symlink(from, to).is_ok() {
            done.symlinks += 1;
            return Ok(());
        }
        if transfer == Transfer::Link {
            return Err(IngestError::Refused {
                message: format!(
                    "cannot link {} into the dataset (hard and symbolic links both failed); \
                     pass --copy to copy the frames: {}",
                    from.display(),
                    to.display()
                ),
            });
        }
    }
    std::fs::copy(from, to).map_err(|source| IngestError::Write {
        path: to.to_owned(),
        source,
    })?;
    done.copies += 1;
    Ok(())
}

#[cfg(unix)]
fn symlink(from: &Path, to: &Path) -> std::io::Result<()> {
    std::os::unix::fs::symlink(from, to)
}

#[cfg(windows)]
fn symlink(from: &Path, to: &Path) -> std::io::Result<()> {
    std::os::windows::fs::symlink_file(from, to)
}

#[cfg(not(any(unix, windows)))]
fn symlink(_from: &Path, _to: &Path) -> std::io::Result<()> {
    Err(std::io::Error::other("no symbolic links here"))
}

/// Splits an image holding RGB and NIR into `rgb/<name>.png` and `nir/<name>.png` of its bit
/// depth; colour channels the map does not name are 0.
fn split_combined(
    path: &Path,
    roles: &[ChannelRole],
    dir: &Path,
    name: &str,
) -> Result<(), IngestError> {
    let image = probe::decode(path)?;
    let (values, channels, bit_depth) = probe::samples(&image, path)?;
    let (width, height) = (image.width(), image.height());
    let index = |role| roles.iter().position(|r| *r == role);
    let (r, g, b, n) = (
        index(ChannelRole::Red),
        index(ChannelRole::Green),
        index(ChannelRole::Blue),
        index(ChannelRole::Nir),
    );
    let pixels = values.chunks_exact(channels.max(1));
    let pick = |px: &[u16], i: Option<usize>| i.and_then(|i| px.get(i)).copied().unwrap_or(0);
    let mut rgb: Vec<u16> = Vec::with_capacity(pixels.len() * 3);
    let mut nir: Vec<u16> = Vec::with_capacity(pixels.len());
    for px in pixels {
        rgb.extend([pick(px, r), pick(px, g), pick(px, b)]);
        nir.push(pick(px, n));
    }
    let bad = || {
        IngestError::image(
            path,
            "internal error: the pixel count does not match the size",
        )
    };
    let (rgb_image, nir_image) = if bit_depth == 8 {
        let narrow = |v: Vec<u16>| v.into_iter().map(|x| x.min(255) as u8).collect::<Vec<u8>>();
        (
            DynamicImage::ImageRgb8(
                ImageBuffer::<Rgb<u8>, _>::from_raw(width, height, narrow(rgb)).ok_or_else(bad)?,
            ),
            DynamicImage::ImageLuma8(
                ImageBuffer::<Luma<u8>, _>::from_raw(width, height, narrow(nir)).ok_or_else(bad)?,
            ),
        )
    } else {
        (
            DynamicImage::ImageRgb16(
                ImageBuffer::<Rgb<u16>, _>::from_raw(width, height, rgb).ok_or_else(bad)?,
            ),
            DynamicImage::ImageLuma16(
                ImageBuffer::<Luma<u16>, _>::from_raw(width, height, nir).ok_or_else(bad)?,
            ),
        )
    };
    for (img, sub) in [(rgb_image, "rgb"), (nir_image, "nir")] {
        let to = dir.join(sub).join(format!("{name}.png"));
        img.save_with_format(&to, image::ImageFormat::Png)
            .map_err(|e| IngestError::image(&to, format!("cannot write the PNG image: {e}")))?;
    }
    Ok(())
}
