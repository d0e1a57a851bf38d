//! `stemmark convert`: annotations to and from LabelMe, COCO and CVAT 1.1.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};

use super::Ui;
use crate::dataset::Dataset;
use crate::interop::coco::CocoOrigin;
use crate::interop::{ImportOptions, InteropFormat, export_dataset, import_with};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CocoOriginArg {
    /// Pixel indices, unless the file looks written by datumaro or CVAT
    Auto,
    /// Continuous coordinates from the top-left corner of the image (datumaro, CVAT)
    Corner,
    /// Pixel indices: the top-left pixel's centre is (0, 0) (COCO tools, detectron2, ours)
    Centre,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum InteropArg {
    Labelme,
    Coco,
    Cvat,
}

impl From<InteropArg> for InteropFormat {
    fn from(a: InteropArg) -> Self {
        match a {
            InteropArg::Labelme => InteropFormat::Labelme,
            InteropArg::Coco => InteropFormat::Coco,
            InteropArg::Cvat => InteropFormat::Cvat,
        }
    }
}

/// Export: `stemmark convert DATASET --to coco --out DIR`.
/// Import: `stemmark convert INPUT --from labelme --into DATASET [--sequence A-W4] [--overwrite]`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// The dataset to export (with --to), or the files to import (with --from): a file or a folder
    pub input: PathBuf,
    /// Export the dataset's annotations in this format
    #[arg(long, value_enum, conflicts_with = "from", requires = "out")]
    pub to: Option<InteropArg>,
    /// Output folder of an export (new or empty)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Import annotations in this format
    #[arg(long, value_enum, requires = "into")]
    pub from: Option<InteropArg>,
    /// The dataset to import into (its frames are matched by image file name)
    #[arg(long)]
    pub into: Option<PathBuf>,
    /// The sequence the imported files belong to (default: from the files or their folders)
    #[arg(long)]
    pub sequence: Option<String>,
    /// Replace annotations the dataset already has
    #[arg(long)]
    pub overwrite: bool,
    /// Refuse the whole import if any shape, frame or file cannot be imported (otherwise those
    /// are left out and listed; exit 1 when some were, 2 when nothing was imported)
    #[arg(long)]
    pub strict: bool,
    /// Replace self-intersecting polygons by their largest simple loop (SEP from that)
    #[arg(long)]
    pub repair_polygons: bool,
    /// Import a label as a class of the dataset, e.g. crop=sugar_beet (repeat or comma-separate)
    #[arg(long, value_delimiter = ',', value_name = "LABEL=CLASS")]
    pub map_label: Vec<String>,
    /// Add unknown labels to the dataset as classes (point or polygon, after their shapes)
    #[arg(long)]
    pub add_classes: bool,
    /// Origin of COCO keypoints: how an import reads them (auto: our export's `info` says, else
    /// corner for datumaro/CVAT files, else centre), and where an export writes them (auto and
    /// centre: pixel indices; corner: for a file that goes through datumaro into CVAT)
    #[arg(long, value_enum, default_value_t = CocoOriginArg::Auto)]
    pub coco_origin: CocoOriginArg,
}

pub fn run(args: &ConvertArgs, ui: &Ui) -> Result<ExitCode> {
    match (args.to, args.from, &args.out, &args.into) {
        (Some(to), None, Some(out), _) => {
            let dataset = Dataset::open(&args.input)?;
            let origin = match args.coco_origin {
                CocoOriginArg::Corner => CocoOrigin::Corner,
                CocoOriginArg::Auto | CocoOriginArg::Centre => CocoOrigin::Centre,
            };
            let files = export_dataset(&dataset, to.into(), out, origin)
                .with_context(|| format!("cannot convert {}", args.input.display()))?;
            ui.say(format!(
                "wrote {} file(s) into {}",
                files.len(),
                out.display()
            ));
            Ok(ExitCode::SUCCESS)
        }
        (None, Some(from), _, Some(into)) => {
            let dataset = Dataset::open(into)?;
            let mut label_map = Vec::new();
            for item in &args.map_label {
                let Some((label, class)) = item.split_once('=') else {
                    bail!("--map-label {item:?}: write LABEL=CLASS, e.g. crop=sugar_beet");
                };
                label_map.push((label.trim().to_owned(), class.trim().to_owned()));
            }
            let options = ImportOptions {
                strict: args.strict,
                repair_polygons: args.repair_polygons,
                label_map,
                add_classes: args.add_classes,
                coco_origin: match args.coco_origin {
                    CocoOriginArg::Auto => CocoOrigin::Auto,
                    CocoOriginArg::Corner => CocoOrigin::Corner,
                    CocoOriginArg::Centre => CocoOrigin::Centre,
                },
            };
            let report = import_with(
                &dataset,
                from.into(),
                &args.input,
                args.sequence.as_deref(),
                args.overwrite,
                &options,
            )
            .with_context(|| format!("cannot import into {}", into.display()))?;
            // The report goes to stderr whatever --quiet says: it is what the user must act on.
            for note in &report.left_out {
                eprintln!("left out: {note}");
            }
            for note in &report.notes {
                ui.say(format!("changed: {note}"));
            }
            if !report.added_classes.is_empty() {
                ui.say(format!(
                    "added classes to dataset.json: {}",
                    report.added_classes.join(", ")
                ));
            }
            ui.say(format!(
                "imported {} plants in {} frames into {}{}",
                report.summary.plants,
                report.summary.frames,
                into.display(),
                if report.left_out.is_empty() {
                    String::new()
                } else {
                    format!("; {} left out (listed above)", report.left_out.len())
                }
            ));
            if report.exit_code() == 2 {
                eprintln!(
                    "error: nothing imported from {}{}",
                    args.input.display(),
                    if report.left_out.is_empty() {
                        " (no annotations found)"
                    } else {
                        ""
                    }
                );
            }
            Ok(ExitCode::from(report.exit_code()))
        }
        _ => bail!(
            "give either --to FORMAT --out DIR (export) or --from FORMAT --into DATASET (import)"
        ),
    }
}
