//! `stemmark convert`: annotations to and from LabelMe, COCO and CVAT 1.1.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};

use super::Ui;
use crate::dataset::Dataset;
use crate::interop::{InteropFormat, export_dataset, import_into, read_annotations};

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
}

pub fn run(args: &ConvertArgs, ui: &Ui) -> Result<()> {
    match (args.to, args.from, &args.out, &args.into) {
        (Some(to), None, Some(out), _) => {
            let dataset = Dataset::open(&args.input)?;
            let files = export_dataset(&dataset, to.into(), out)
                .with_context(|| format!("cannot convert {}", args.input.display()))?;
            ui.say(format!(
                "wrote {} file(s) into {}",
                files.len(),
                out.display()
            ));
            Ok(())
        }
        (None, Some(from), _, Some(into)) => {
            let dataset = Dataset::open(into)?;
            let read = read_annotations(
                from.into(),
                &args.input,
                args.sequence.as_deref(),
                &dataset.meta,
            )?;
            let summary = import_into(&dataset, &read, args.overwrite, &args.input)
                .with_context(|| format!("cannot import into {}", into.display()))?;
            ui.say(format!(
                "imported {} plants in {} frames into {}",
                summary.plants,
                summary.frames,
                into.display()
            ));
            Ok(())
        }
        _ => bail!(
            "give either --to FORMAT --out DIR (export) or --from FORMAT --into DATASET (import)"
        ),
    }
}
