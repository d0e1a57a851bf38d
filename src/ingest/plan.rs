//! Planning a sequence: the request, the frames paired from the camera folders and every file's
//! header checked, before anything is written.

use std::path::{Path, PathBuf};

use image::metadata::Orientation;

use super::{ImageFile, ImageInfo, IngestError, is_image_name, pair, probe};
use crate::dataset::{Dataset, DatasetError, Layout, canonical_sequence_id};

/// What each channel of a combined (RGB + NIR in one file) image holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChannelRole {
    Red,
    Green,
    Blue,
    Nir,
    /// A channel to leave out (`_`).
    Unused,
}

/// Parses `r,g,b,nir` (also `red`, `green`, `blue`, `n`, `_`), one role per file channel.
pub fn parse_channel_map(spec: &str) -> Result<Vec<ChannelRole>, IngestError> {
    let roles = spec
        .split(',')
        .map(|s| match s.trim().to_ascii_lowercase().as_str() {
            "r" | "red" => Ok(ChannelRole::Red),
            "g" | "green" => Ok(ChannelRole::Green),
            "b" | "blue" => Ok(ChannelRole::Blue),
            "n" | "nir" => Ok(ChannelRole::Nir),
            "_" | "-" | "x" => Ok(ChannelRole::Unused),
            other => Err(IngestError::refused(format!(
                "channel {other:?} in --channels {spec:?}: use r, g, b, nir or _ (unused), one per \
                 channel of the file"
            ))),
        })
        .collect::<Result<Vec<_>, _>>()?;
    if !(1..=4).contains(&roles.len()) {
        return Err(IngestError::refused(format!(
            "--channels {spec:?} names {} channels; images have 1 to 4",
            roles.len()
        )));
    }
    for needed in [ChannelRole::Red, ChannelRole::Nir] {
        if !roles.contains(&needed) {
            return Err(IngestError::refused(format!(
                "--channels {spec:?} has no {} channel",
                if needed == ChannelRole::Red {
                    "red (r)"
                } else {
                    "NIR (nir)"
                }
            )));
        }
    }
    Ok(roles)
}

/// Where a sequence's frames come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FrameSource {
    /// RGB and NIR in separate folders, paired by name.
    Separate { rgb: PathBuf, nir: PathBuf },
    /// RGB and NIR in one file per frame, channels as `channels` says (default `r,g,b,nir`).
    Combined {
        dir: PathBuf,
        channels: Option<Vec<ChannelRole>>,
    },
}

/// How frames get into the dataset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Transfer {
    /// A hard link where the file system allows, else a symbolic link, else a copy.
    #[default]
    Auto,
    /// A hard link, else a symbolic link; an error where neither works.
    Link,
    Copy,
}

/// What `stemmark add-sequence` is told.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SequenceRequest {
    /// `A-W4`.
    pub id: String,
    /// Default: from the id (`A-W4` → 4).
    pub weeks: Option<u32>,
    /// ISO 8601 date, `2016-05-12`.
    pub date: Option<String>,
    pub poses: Option<PathBuf>,
    pub source: FrameSource,
    pub transfer: Transfer,
    /// Read the images' headers only (a dry run): sizes, channels and depths are checked, but a
    /// file cut short and a 3-channel NIR image whose channels differ are found only by a plan
    /// that decodes (the one a real add makes before it writes anything).
    pub headers_only: bool,
}

/// One frame to be added.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlannedFrame {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub input: FrameInput,
}

/// The files of a planned frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FrameInput {
    Pair {
        rgb: ImageInfo,
        nir: ImageInfo,
    },
    Combined {
        image: ImageInfo,
        channels: Vec<ChannelRole>,
    },
}

/// Everything [`add_sequence`] will do, checked; shown to the user before anything is written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SequencePlan {
    pub dataset: PathBuf,
    pub request: SequenceRequest,
    pub frames: Vec<PlannedFrame>,
    /// Images left out: RGB without NIR and NIR without RGB.
    pub rgb_only: Vec<PathBuf>,
    pub nir_only: Vec<PathBuf>,
    /// Other things worth telling (frames of different sizes, poses without a frame, …).
    pub notes: Vec<String>,
}

impl SequencePlan {
    /// The frame sizes, `W×H (n frames)`, most frequent first.
    pub fn sizes(&self) -> Vec<(u32, u32, usize)> {
        let mut sizes: Vec<(u32, u32, usize)> = Vec::new();
        for f in &self.frames {
            match sizes
                .iter_mut()
                .find(|(w, h, _)| *w == f.width && *h == f.height)
            {
                Some(s) => s.2 += 1,
                None => sizes.push((f.width, f.height, 1)),
            }
        }
        sizes.sort_by_key(|s| std::cmp::Reverse(s.2));
        sizes
    }
}

/// A sequence id is one folder name: letters, digits, `-`, `_` and `.`, not starting with `.`.
fn check_id(id: &str) -> Result<(), IngestError> {
    let fine = !id.is_empty()
        && !id.starts_with('.')
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if fine {
        Ok(())
    } else {
        Err(IngestError::refused(format!(
            "sequence id {id:?}: use letters, digits, '-', '_' and '.' (like A-W4)"
        )))
    }
}

/// `YYYY-MM-DD` with a month of 1–12 and a day of 1–31.
fn check_date(date: &str) -> Result<(), IngestError> {
    let parts: Vec<&str> = date.split('-').collect();
    let number = |s: &str, len: usize| {
        (s.len() == len && s.bytes().all(|b| b.is_ascii_digit()))
            .then(|| s.parse::<u32>().ok())
            .flatten()
    };
    let ok = match parts.as_slice() {
        [y, m, d] => {
            number(y, 4).is_some()
                && number(m, 2).is_some_and(|m| (1..=12).contains(&m))
                && number(d, 2).is_some_and(|d| (1..=31).contains(&d))
        }
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(IngestError::refused(format!(
            "date {date:?} is not an ISO 8601 date like 2016-05-12"
        )))
    }
}

/// The image files of `dir` in natural order. Two files of one stem (`0001.png` and
/// `0001.tif`) are refused, naming both; so is a folder without images.
pub fn list_images(dir: &Path) -> Result<Vec<ImageFile>, IngestError> {
    let read_error = |source| IngestError::Read {
        path: dir.to_owned(),
        source,
    };
    let mut files: Vec<ImageFile> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read_error)? {
        let path = entry.map_err(read_error)?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            return Err(IngestError::image(
                &path,
                "the file name is not valid UTF-8",
            ));
        };
        if name.starts_with('.') || !is_image_name(&path) || path.is_dir() {
            continue;
        }
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_owned();
        files.push(ImageFile { stem, path });
    }
    if files.is_empty() {
        return Err(IngestError::NoImages {
            path: dir.to_owned(),
        });
    }
    files.sort_by(|a, b| {
        crate::dataset::names::natural_cmp(&a.stem, &b.stem).then_with(|| a.path.cmp(&b.path))
    });
    for w in files.windows(2) {
        if let [a, b] = w
            && a.stem == b.stem
        {
            return Err(IngestError::TwoFormats {
                frame: a.stem.clone(),
                first: a.path.clone(),
                second: b.path.clone(),
            });
        }
    }
    Ok(files)
}

/// Checks a request against the dataset and the files, reading every image's header (and the
/// pixels of colour NIR images, whose channels must be equal): the plan of what
/// [`add_sequence`] will write. Writes nothing.
pub fn plan_sequence(
    dataset: &Path,
    request: &SequenceRequest,
) -> Result<SequencePlan, IngestError> {
    check_id(&request.id)?;
    if let Some(date) = &request.date {
        check_date(date)?;
    }
    let ds = Dataset::open(dataset)?;
    if ds.layout != Layout::Native {
        return Err(DatasetError::ReadOnly {
            path: ds.root.clone(),
        }
        .into());
    }
    let canonical = canonical_sequence_id(&request.id);
    if let Some(seq) = ds
        .sequences
        .iter()
        .find(|s| canonical_sequence_id(s.id()) == canonical || s.dir.ends_with(&request.id))
    {
        return Err(IngestError::IdClash {
            id: request.id.clone(),
            existing: seq.id().to_owned(),
            path: seq.dir.clone(),
        });
    }
    let sequences_dir = ds.root.join("sequences");
    if let Ok(entries) = std::fs::read_dir(&sequences_dir) {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if !name.starts_with('.') && canonical_sequence_id(&name) == canonical {
                return Err(IngestError::IdClash {
                    id: request.id.clone(),
                    existing: name,
                    path: entry.path(),
                });
            }
        }
    }
    let mut plan = SequencePlan {
        dataset: ds.root.clone(),
        request: request.clone(),
        frames: Vec::new(),
        rgb_only: Vec::new(),
        nir_only: Vec::new(),
        notes: Vec::new(),
    };
    match &request.source {
        FrameSource::Separate { rgb, nir } => {
            plan_separate(&mut plan, rgb, nir, request.headers_only)?
        }
        FrameSource::Combined { dir, channels } => plan_combined(&mut plan, dir, channels)?,
    }
    if let Some(poses) = &request.poses {
        let table = crate::dataset::read_poses(poses)?;
        let coverage = table.coverage(plan.frames.iter().map(|f| f.name.as_str()));
        if !coverage.frames_without_pose.is_empty() {
            plan.notes.push(format!(
                "{} frame(s) have no pose in {} (first: {})",
                coverage.frames_without_pose.len(),
                poses.display(),
                coverage
                    .frames_without_pose
                    .first()
                    .cloned()
                    .unwrap_or_default()
            ));
        }
        if let Some((frame, line)) = coverage.unknown_frames.first() {
            return Err(IngestError::refused(format!(
                "line {line}: the pose of frame {frame:?} names no frame of the sequence \
                 ({} such pose(s)): {}",
                coverage.unknown_frames.len(),
                poses.display()
            )));
        }
    }
    if let Some(note) = orientation_note(&plan.frames) {
        plan.notes.push(note);
    }
    if plan.sizes().len() > 1 {
        plan.notes.push(format!(
            "the frames have {} different sizes: {}",
            plan.sizes().len(),
            plan.sizes()
                .iter()
                .map(|(w, h, n)| format!("{w}×{h} ({n})"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(plan)
}

/// Says how many of the frames' images carry an EXIF orientation, which the dataset applies.
fn orientation_note(frames: &[PlannedFrame]) -> Option<String> {
    let turned: Vec<&ImageInfo> = frames
        .iter()
        .flat_map(|f| match &f.input {
            FrameInput::Pair { rgb, nir } => vec![rgb, nir],
            FrameInput::Combined { image, .. } => vec![image],
        })
        .filter(|info| info.orientation != Orientation::NoTransforms)
        .collect();
    let first = turned.first()?;
    Some(format!(
        "{} image(s) carry an EXIF orientation (first {}: orientation {}): stemmark shows and \
         annotates them upright, as LabelMe and image viewers do, and gives their upright size",
        turned.len(),
        first.path.display(),
        first.orientation.to_exif()
    ))
}

fn plan_separate(
    plan: &mut SequencePlan,
    rgb_dir: &Path,
    nir_dir: &Path,
    headers_only: bool,
) -> Result<(), IngestError> {
    let rgb = list_images(rgb_dir)?;
    let nir = list_images(nir_dir)?;
    let pairs = pair(&rgb, &nir);
    if pairs.pairs.is_empty() {
        let first = |f: &[ImageFile]| {
            f.first()
                .and_then(|f| f.path.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        return Err(IngestError::NothingPaired {
            rgb_dir: rgb_dir.to_owned(),
            rgb_count: rgb.len(),
            nir_dir: nir_dir.to_owned(),
            nir_count: nir.len(),
            first_rgb: first(&rgb),
            first_nir: first(&nir),
        });
    }
    for (name, rgb_path, nir_path) in &pairs.pairs {
        let rgb_info = probe(rgb_path)?;
        if rgb_info.four_band_tiff {
            return Err(IngestError::image(
                rgb_path,
                "a TIFF of 4 bands that are not RGB + alpha (RGB and an unspecified band, or 4 \
                 MINISBLACK bands): if it holds RGB and NIR, add the folder with --rgbn DIR \
                 (and --channels if the bands are not r,g,b,nir)",
            ));
        }
        if !matches!(rgb_info.channels, 3 | 4) {
            return Err(IngestError::image(
                rgb_path,
                format!(
                    "an RGB image needs 3 channels (or 4 with alpha), this one has {}",
                    rgb_info.channels
                ),
            ));
        }
        // Decoded once here, so that a file cut short is named now, not when it is opened.
        if !headers_only {
            probe::decode(rgb_path)?;
        }
        let nir_info = probe(nir_path)?;
        check_nir(&nir_info, headers_only)?;
        if (rgb_info.width, rgb_info.height) != (nir_info.width, nir_info.height) {
            return Err(IngestError::SizeMismatch {
                frame: name.clone(),
                rgb: rgb_path.clone(),
                rgb_w: rgb_info.width,
                rgb_h: rgb_info.height,
                nir: nir_path.clone(),
                nir_w: nir_info.width,
                nir_h: nir_info.height,
            });
        }
        plan.frames.push(PlannedFrame {
            name: name.clone(),
            width: rgb_info.width,
            height: rgb_info.height,
            input: FrameInput::Pair {
                rgb: rgb_info,
                nir: nir_info,
            },
        });
    }
    check_frame_names(&plan.frames)?;
    plan.rgb_only = pairs.rgb_only;
    plan.nir_only = pairs.nir_only;
    Ok(())
}

/// A NIR image is one channel, or a colour image whose channels are all equal (some cameras
/// write gray as RGB): the dataset reads channel 0 of it.
fn check_nir(info: &ImageInfo, headers_only: bool) -> Result<(), IngestError> {
    match info.channels {
        _ if headers_only && info.channels != 2 => Ok(()),
        1 => probe::decode(&info.path).map(|_| ()),
        2 => Err(IngestError::image(
            &info.path,
            format!(
                "a NIR image needs one channel; this one has 2 samples per pixel ({}-bit), which \
                 stemmark cannot tell apart: save the NIR channel alone",
                info.bit_depth
            ),
        )),
        _ => {
            let image = probe::decode(&info.path)?;
            let (values, channels, _) = probe::samples(&image, &info.path)?;
            match probe::first_colour_pixel(&values, channels, info.width) {
                None => Ok(()),
                Some((x, y)) => Err(IngestError::image(
                    &info.path,
                    format!(
                        "a NIR image needs one channel; this one has {channels} channels that \
                         differ (first at pixel x {x}, y {y}), so which one holds NIR is unknown: \
                         save the NIR channel alone, or give RGB and NIR in one file with \
                         --rgbn and --channels"
                    ),
                )),
            }
        }
    }
}

fn check_frame_names(frames: &[PlannedFrame]) -> Result<(), IngestError> {
    let mut seen = std::collections::HashSet::new();
    for f in frames {
        if !seen.insert(f.name.as_str()) {
            return Err(IngestError::refused(format!(
                "two frames would be named {:?}; rename the input files",
                f.name
            )));
        }
    }
    Ok(())
}

fn plan_combined(
    plan: &mut SequencePlan,
    dir: &Path,
    channels: &Option<Vec<ChannelRole>>,
) -> Result<(), IngestError> {
    for file in list_images(dir)? {
        let info = probe(&file.path)?;
        let roles = match channels {
            Some(roles) => roles.clone(),
            None if info.channels == 4 => vec![
                ChannelRole::Red,
                ChannelRole::Green,
                ChannelRole::Blue,
                ChannelRole::Nir,
            ],
            None => {
                return Err(IngestError::image(
                    &file.path,
                    format!(
                        "an RGBN image needs 4 channels (R, G, B, NIR), this one has {}; for a \
                         false-colour image say what each channel holds with --channels \
                         (e.g. nir,r,g)",
                        info.channels
                    ),
                ));
            }
        };
        if roles.len() != usize::from(info.channels) {
            return Err(IngestError::image(
                &file.path,
                format!(
                    "--channels names {} channels, the image has {}",
                    roles.len(),
                    info.channels
                ),
            ));
        }
        plan.frames.push(PlannedFrame {
            name: file.stem.clone(),
            width: info.width,
            height: info.height,
            input: FrameInput::Combined {
                image: info,
                channels: roles,
            },
        });
    }
    let missing: Vec<&str> = [(ChannelRole::Green, "green"), (ChannelRole::Blue, "blue")]
        .iter()
        .filter(|(role, _)| {
            plan.frames.first().is_some_and(|f| match &f.input {
                FrameInput::Combined { channels, .. } => !channels.contains(role),
                FrameInput::Pair { .. } => false,
            })
        })
        .map(|(_, name)| *name)
        .collect();
    if !missing.is_empty() {
        plan.notes.push(format!(
            "the images have no {} channel: the RGB images get 0 there",
            missing.join(" or ")
        ));
    }
    plan.notes.push(
        "RGB and NIR come in one file: each frame is split into an RGB and a NIR PNG (the \
         dataset keeps them in separate files)"
            .to_owned(),
    );
    Ok(())
}
