//! `stemmark new` and `stemmark add-sequence`: a dataset from a camera's folders.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use super::Ui;
use crate::dataset::Camera;
use crate::ingest::{
    FrameSource, NewDataset, SequencePlan, SequenceRequest, Transfer, add_sequence, create_dataset,
    parse_channel_map, parse_classes, plan_sequence,
};

/// `stemmark new DATASET [--name N] [--classes …] [--gsd-mm 0.3] [--camera-height-m H --fx …]`.
#[derive(Debug, Args)]
pub struct NewArgs {
    /// The new dataset's folder (created; must not hold a dataset)
    pub dataset: PathBuf,
    /// Name of the dataset (default: the folder's name)
    #[arg(long)]
    pub name: Option<String>,
    /// Classes as name:point or name:polygon, comma-separated
    /// (default: sugar_beet:point,dicot_weed:point,grass_weed:polygon)
    #[arg(long)]
    pub classes: Option<String>,
    /// Ground sampling distance in mm per full-resolution pixel (default: height / fx with a
    /// camera, else none: evaluation thresholds are then in pixels)
    #[arg(long)]
    pub gsd_mm: Option<f64>,
    /// Camera height above the ground in metres (with --fx, --cx, --cy: a nadir pinhole camera,
    /// for landmark maps)
    #[arg(long, requires_all = ["fx", "cx", "cy"])]
    pub camera_height_m: Option<f64>,
    /// Horizontal focal length in pixels
    #[arg(long, requires = "camera_height_m")]
    pub fx: Option<f64>,
    /// Vertical focal length in pixels (default: --fx)
    #[arg(long, requires = "camera_height_m")]
    pub fy: Option<f64>,
    /// Principal point x in pixels
    #[arg(long, requires = "camera_height_m")]
    pub cx: Option<f64>,
    /// Principal point y in pixels
    #[arg(long, requires = "camera_height_m")]
    pub cy: Option<f64>,
}

/// `stemmark add-sequence DATASET --id A-W4 (--rgb DIR --nir DIR | --rgbn DIR) …`.
#[derive(Debug, Args)]
pub struct AddSequenceArgs {
    /// The dataset (made with `stemmark new`)
    pub dataset: PathBuf,
    /// Sequence id, e.g. A-W4 (letter, weeks after germination)
    #[arg(long)]
    pub id: String,
    /// Folder of RGB images (PNG, TIFF or JPEG; 8 or 16 bits)
    #[arg(long, requires = "nir", conflicts_with = "rgbn")]
    pub rgb: Option<PathBuf>,
    /// Folder of NIR images, paired with the RGB ones by name (equal stems, or equal after a
    /// prefix or suffix such as _rgb / _nir)
    #[arg(long, requires = "rgb")]
    pub nir: Option<PathBuf>,
    /// Folder of images holding RGB and NIR in one file (4 channels R, G, B, NIR by default)
    #[arg(long)]
    pub rgbn: Option<PathBuf>,
    /// What each channel of the --rgbn images holds, e.g. nir,r,g for a false-colour camera
    /// (r, g, b, nir, _ for unused)
    #[arg(long, requires = "rgbn")]
    pub channels: Option<String>,
    /// Weeks after germination (default: from the id, A-W4 → 4)
    #[arg(long)]
    pub weeks: Option<u32>,
    /// Recording date, e.g. 2016-05-12
    #[arg(long)]
    pub date: Option<String>,
    /// Camera poses (frame,x_m,y_m,yaw_rad), copied into the sequence
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// Copy the frames (default: hard links where the file system allows, else symbolic links,
    /// else copies)
    #[arg(long, conflicts_with = "link")]
    pub copy: bool,
    /// Link the frames, and fail where they cannot be linked
    #[arg(long)]
    pub link: bool,
    /// Show the pairing and write nothing (reads the images' headers only)
    #[arg(long)]
    pub dry_run: bool,
}

pub fn new(args: &NewArgs, ui: &Ui) -> Result<()> {
    let classes = args.classes.as_deref().map(parse_classes).transpose()?;
    let camera = match (args.camera_height_m, args.fx, args.cx, args.cy) {
        (Some(height_m), Some(fx_px), Some(cx_px), Some(cy_px)) => Some(Camera {
            height_m,
            fx_px,
            fy_px: args.fy.unwrap_or(fx_px),
            cx_px,
            cy_px,
            extra: Default::default(),
        }),
        (None, ..) => None,
        _ => bail!("a camera needs --camera-height-m, --fx, --cx and --cy"),
    };
    let request = NewDataset {
        name: args.name.clone(),
        classes,
        gsd_mm_per_px: args.gsd_mm,
        camera,
    };
    let dataset = create_dataset(&args.dataset, &request)?;
    let meta = &dataset.meta;
    ui.say(format!(
        "created {} ({}): classes {}; σ {} px at 1/{} resolution; {}",
        dataset.root.join("dataset.json").display(),
        meta.name,
        meta.classes
            .iter()
            .map(|c| format!("{} ({:?})", c.name, c.geometry).to_lowercase())
            .collect::<Vec<_>>()
            .join(", "),
        meta.default_sigma_px,
        meta.network_downsample,
        match meta.gsd_mm_per_px {
            Some(g) => format!("{g} mm per pixel"),
            None => "no ground sampling distance (thresholds in pixels; --gsd-mm sets one)".into(),
        }
    ));
    ui.say(format!(
        "next: stemmark add-sequence {} --id A-W4 --rgb RGB_DIR --nir NIR_DIR",
        args.dataset.display()
    ));
    Ok(())
}

pub fn add(args: &AddSequenceArgs, ui: &Ui) -> Result<()> {
    let source = match (&args.rgb, &args.nir, &args.rgbn) {
        (Some(rgb), Some(nir), None) => FrameSource::Separate {
            rgb: rgb.clone(),
            nir: nir.clone(),
        },
        (None, None, Some(dir)) => FrameSource::Combined {
            dir: dir.clone(),
            channels: args
                .channels
                .as_deref()
                .map(parse_channel_map)
                .transpose()?,
        },
        _ => bail!("give either --rgb DIR --nir DIR, or --rgbn DIR"),
    };
    let request = SequenceRequest {
        id: args.id.clone(),
        weeks: args.weeks,
        date: args.date.clone(),
        poses: args.poses.clone(),
        source,
        transfer: if args.copy {
            Transfer::Copy
        } else if args.link {
            Transfer::Link
        } else {
            Transfer::Auto
        },
        headers_only: args.dry_run,
    };
    let plan = plan_sequence(&args.dataset, &request)?;
    for line in plan_lines(&plan) {
        ui.say(line);
    }
    if args.dry_run {
        ui.say(
            "dry run: nothing written; only the images' headers were read (a file cut short is \
             found when the sequence is added)",
        );
        return Ok(());
    }
    let added = add_sequence(&plan)?;
    let how: Vec<String> = added
        .transfers()
        .into_iter()
        .map(|(n, what)| format!("{n} file(s) {what}"))
        .collect();
    ui.say(format!(
        "added sequence {} with {} frame(s) ({}): {}",
        plan.request.id,
        added.frames,
        how.join(", "),
        added.dir.display()
    ));
    Ok(())
}

/// The plan as lines for the user: pairs, sizes, leftovers, notes.
pub fn plan_lines(plan: &SequencePlan) -> Vec<String> {
    let mut lines = vec![format!(
        "{} frame(s) for sequence {}: {}",
        plan.frames.len(),
        plan.request.id,
        plan.sizes()
            .iter()
            .map(|(w, h, n)| format!("{w}×{h} ({n})"))
            .collect::<Vec<_>>()
            .join(", ")
    )];
    for (what, files) in [
        ("RGB image without a NIR image", &plan.rgb_only),
        ("NIR image without an RGB image", &plan.nir_only),
    ] {
        for f in files {
            lines.push(format!("left out, {what}: {}", f.display()));
        }
    }
    lines.extend(plan.notes.iter().map(|n| format!("note: {n}")));
    lines
}
