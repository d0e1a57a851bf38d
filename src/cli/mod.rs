//! The command-line interface: clap subcommands that only call the library core.
//!
//! Every batch step the GUI does is here too. Errors get their context (which file, which step)
//! here, at the edge, and are printed once by [`main`].

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

mod commands;
pub mod convert;
pub mod export;
pub mod ingest;
pub mod landmarks;
pub mod predict;
pub mod suggest;
pub mod train;

pub use commands::{DetectArgs, EvalArgs, GtArgs};

/// stemmark: locate plants by their stem emerging points (SEPs) in RGB + NIR field images.
///
/// Annotate SEPs, render Gaussian ground-truth likelihood maps, extract SEPs from likelihood maps,
/// and score them with precision-recall curves, as in Kraemer et al., "From Plants to Landmarks".
#[derive(Debug, Parser)]
#[command(name = "stemmark", version, propagate_version = true)]
pub struct Cli {
    /// More diagnostics on stderr (-v: debug, -vv: trace); RUST_LOG overrides
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// No progress bars and no summaries, only errors
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Create a new, empty dataset (dataset.json with defaults for everything not given)
    New(ingest::NewArgs),
    /// Add a sequence from folders of camera images (RGB and NIR paired by name)
    AddSequence(ingest::AddSequenceArgs),
    /// Check a dataset against the schema and for semantic problems; exit 1 if there are any
    Validate(ValidateArgs),
    /// Generate a synthetic field dataset (seeded, byte-for-byte reproducible)
    Synth(SynthArgs),
    /// Render the ground-truth likelihood map of every annotated frame as float32 .npy
    Gt(GtArgs),
    /// Extract SEPs from likelihood maps (.npy) into predictions files
    Detect(DetectArgs),
    /// Run the built-in network (or an ONNX model) over a dataset's frames and extract their SEPs
    Predict(predict::PredictArgs),
    /// Score predictions against a dataset's annotations: PR curves, AP and MAD
    Eval(EvalArgs),
    /// Generate the demo dataset, then run validate, gt, detect and eval on it
    Demo(DemoArgs),
    /// Open the annotation workbench (the default without a subcommand)
    #[cfg(feature = "gui")]
    Gui(GuiArgs),
    /// Export sequence-disjoint training/validation/test splits with augmentation (.npy)
    Export(export::ExportArgs),
    /// Convert annotations to or from LabelMe, COCO and CVAT 1.1
    Convert(convert::ConvertArgs),
    /// Build a metric landmark map of a sequence from its SEPs and camera poses
    Landmarks(landmarks::LandmarksArgs),
    /// Compare two landmark maps: matches, outliers, precision, recall, errors, plots
    CompareMaps(landmarks::CompareMapsArgs),
    /// Fine-tune the model on a dataset's done and reviewed frames (runs the training package)
    Train(train::TrainArgs),
    /// Rank a sequence's unfinished frames by how unsure the model is of them: annotate those next
    Suggest(suggest::SuggestArgs),
}

#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// The dataset folder (our format or the plantcentroids layout)
    pub dataset: PathBuf,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output folder (must be empty, or an earlier synth output)
    #[arg(long)]
    pub out: PathBuf,
    /// Random seed: the same seed gives the same bytes
    #[arg(long, default_value_t = crate::synthetic::SynthConfig::default().seed)]
    pub seed: u64,
    /// Sequence ids to generate, e.g. A-W4,B-W6 (weeks after germination from the id)
    #[arg(long, value_delimiter = ',')]
    pub sequences: Option<Vec<String>>,
    /// Frames per sequence
    #[arg(long)]
    pub frames: Option<usize>,
    /// Put a sequence on a named field, e.g. E-W5=A: sequences on one field are runs of it
    /// (same plants, grown). Repeat or comma-separate. Others are on a field of their own.
    #[arg(long = "field", value_delimiter = ',', value_name = "SEQ=FIELD")]
    pub fields: Vec<String>,
    /// Bit depth of the PNG images
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(["8", "16"]))]
    pub bit_depth: Option<String>,
    /// The recorded poses' errors: drawn anew for every frame, or correlated along the run as
    /// GNSS fused with odometry gives (same distribution per frame: 50 % under 3.1 mm, 95 %
    /// under 7.9 mm)
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(["independent", "correlated"]), default_value = "independent")]
    pub pose_errors: String,
}

#[derive(Debug, Args)]
pub struct GuiArgs {
    /// The dataset folder (our format or the plantcentroids layout); without it, the built-in
    /// demo dataset, generated into the user's data folder on first run
    pub dataset: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Working folder: dataset/, gt/, pred/ and report/ go inside it
    #[arg(long, default_value = "stemmark-demo")]
    pub out: PathBuf,
    /// Frames per sequence of the generated dataset
    #[arg(long)]
    pub frames: Option<usize>,
}

/// Parses the command line, runs the command and turns its outcome into an exit code:
/// 0 success, 1 problems found (validate), 2 an error.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing(cli.verbose, cli.quiet);
    let ui = Ui { quiet: cli.quiet };
    let outcome = match cli.command {
        #[cfg(feature = "gui")]
        None => crate::gui::run(None).map(|()| ExitCode::SUCCESS),
        #[cfg(feature = "gui")]
        Some(Command::Gui(args)) => crate::gui::run(args.dataset).map(|()| ExitCode::SUCCESS),
        #[cfg(not(feature = "gui"))]
        None => {
            use clap::CommandFactory;
            let _ = Cli::command().print_help();
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::New(args)) => ingest::new(&args, &ui).map(|()| ExitCode::SUCCESS),
        Some(Command::AddSequence(args)) => ingest::add(&args, &ui).map(|()| ExitCode::SUCCESS),
        Some(Command::Validate(args)) => commands::validate(&args, &ui),
        Some(Command::Synth(args)) => commands::synth(&args, &ui).map(|()| ExitCode::SUCCESS),
        Some(Command::Gt(args)) => commands::gt(&args, &ui).map(|_| ExitCode::SUCCESS),
        Some(Command::Detect(args)) => commands::detect(&args, &ui).map(|_| ExitCode::SUCCESS),
        Some(Command::Predict(args)) => predict::run(&args, &ui).map(|_| ExitCode::SUCCESS),
        Some(Command::Eval(args)) => commands::eval(&args, &ui).map(|_| ExitCode::SUCCESS),
        Some(Command::Demo(args)) => commands::demo(&args, &ui).map(|()| ExitCode::SUCCESS),
        Some(Command::Export(args)) => export::run(&args, &ui).map(|()| ExitCode::SUCCESS),
        Some(Command::Convert(args)) => convert::run(&args, &ui),
        Some(Command::Landmarks(args)) => {
            landmarks::landmarks(&args, &ui).map(|()| ExitCode::SUCCESS)
        }
        Some(Command::CompareMaps(args)) => {
            landmarks::compare(&args, &ui).map(|()| ExitCode::SUCCESS)
        }
        Some(Command::Train(args)) => train::run(&args, &ui).map(|()| ExitCode::SUCCESS),
        Some(Command::Suggest(args)) => suggest::run(&args, &ui).map(|_| ExitCode::SUCCESS),
    };
    match outcome {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(2)
        }
    }
}

fn init_tracing(verbose: u8, quiet: bool) {
    let default = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "stemmark=debug,warn",
        (false, _) => "stemmark=trace,info",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// What a command may show the user besides its files.
pub struct Ui {
    pub quiet: bool,
}

impl Ui {
    /// A progress bar on stderr; hidden with `--quiet` (and by indicatif when stderr is no terminal).
    pub fn progress(&self, len: usize, message: &str) -> ProgressBar {
        if self.quiet {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(len as u64);
        if let Ok(style) =
            ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(message.to_owned());
        bar
    }

    /// A line for the user on stdout, unless `--quiet`.
    pub fn say(&self, line: impl std::fmt::Display) {
        if !self.quiet {
            print_line(line);
        }
    }
}

/// Writes one line to standard output. A reader that went away (`stemmark … | head`) is not an
/// error worth a panic, as `println!` would make it: the line is dropped and the work goes on.
pub(crate) fn print_line(line: impl std::fmt::Display) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "{line}");
}

/// Makes sure `dir` can take a command's output without overwriting anything else: it must not
/// exist, be empty, or hold the `marker` file an earlier run of the same command wrote, or the
/// mark of an earlier run of it that did not finish (killed, disk full): that run is redone.
/// The mark is left in `dir` until [`finish_output_dir`].
pub fn prepare_output_dir(dir: &Path, marker: &str, command: &str) -> Result<()> {
    let unfinished = dir.join(unfinished_mark(command));
    if dir.exists() {
        if !dir.is_dir() {
            bail!(
                "the output path exists and is not a folder: {}",
                dir.display()
            );
        }
        let mut entries =
            std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
        let empty = entries.next().is_none();
        if !empty && !dir.join(marker).is_file() && !unfinished.is_file() {
            bail!(
                "the output folder is not empty and is not an earlier `stemmark {command}` output \
                 (no {marker}); choose another folder: {}",
                dir.display()
            );
        }
    }
    if unfinished.is_file() {
        // A run of this command was killed here: the temporary files of its writes in flight
        // go (this folder is stemmark's own, its mark says so).
        remove_temporaries(dir, 2);
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::write(
        &unfinished,
        format!("stemmark {command} is writing this folder\n"),
    )
    .with_context(|| format!("cannot write {}", unfinished.display()))
}

/// Removes the `.stemmark-*.tmp` files an atomic write left under `dir`, `depth` levels deep.
fn remove_temporaries(dir: &Path, depth: usize) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.filter_map(Result::ok) {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() && depth > 1 {
            remove_temporaries(&path, depth - 1);
        } else if kind.is_file() && name.starts_with(".stemmark-") && name.ends_with(".tmp") {
            match std::fs::remove_file(&path) {
                Ok(()) => tracing::info!("removed what a killed run left: {}", path.display()),
                Err(e) => tracing::warn!("cannot remove {}: {e}", path.display()),
            }
        }
    }
}

/// Removes the mark of [`prepare_output_dir`] once the command's own marker is written.
pub fn finish_output_dir(dir: &Path, command: &str) -> Result<()> {
    let unfinished = dir.join(unfinished_mark(command));
    match std::fs::remove_file(&unfinished) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("cannot remove {}", unfinished.display()))
        }
        _ => Ok(()),
    }
}

/// The file that marks an output folder a run of `command` has not finished writing.
pub fn unfinished_mark(command: &str) -> String {
    crate::predictions::unfinished_mark(command)
}
