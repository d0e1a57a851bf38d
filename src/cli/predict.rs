//! `stemmark predict`: run a likelihood model over a dataset's frames and extract their SEPs.

use std::path::PathBuf;
use std::sync::mpsc::sync_channel;

use anyhow::{Context, Result, anyhow};
use clap::Args;
use ndarray::Array2;

use super::commands::select_sequences;
use super::{Ui, finish_output_dir, prepare_output_dir};
use crate::dataset::{Dataset, Predictions, SCHEMA_VERSION, load_frame_image};
use crate::detection::Detection;
use crate::export::StackedImage;
use crate::network::Network;
use crate::predictions::{PREDICT_MARKER, write_map, write_marker, write_predictions};

#[derive(Debug, Args)]
pub struct PredictArgs {
    /// The dataset folder (our format or the plantcentroids layout)
    pub dataset: PathBuf,
    /// An ONNX model that follows stemmark's model contract (default: the built-in model)
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Only these sequences (repeat or comma-separate; A-W4 and A_W4 both work)
    #[arg(long, value_delimiter = ',')]
    pub sequence: Vec<String>,
    /// Also keep each likelihood map, as <sequence>/<frame>.npy (float32, the network's size)
    #[arg(long)]
    pub save_maps: bool,
    /// Threads of one inference (default: all cores)
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run the model on onnxruntime, loaded from this library (e.g. the libonnxruntime.so of
    /// the PyPI onnxruntime wheel) instead of tract; needs a build with `--features onnxruntime`
    #[arg(long, env = "STEMMARK_ONNXRUNTIME", value_name = "LIB")]
    pub onnxruntime: Option<PathBuf>,
    /// Output folder: <sequence>/<frame>.json, as `stemmark eval` reads it
    #[arg(long)]
    pub out: PathBuf,
}

/// One frame to predict: its sequence id, name and image paths.
struct Job<'a> {
    sequence: &'a str,
    frame: &'a crate::dataset::Frame,
}

/// Loads the model, then runs the frames through a three-stage pipeline: one thread decodes
/// and downsamples the next frame while this one infers and a third extracts and writes the
/// previous one. Stops at the first frame that cannot be read, naming it.
pub fn run(args: &PredictArgs, ui: &Ui) -> Result<usize> {
    let mut network = match &args.model {
        Some(path) => Network::load(path)?,
        None => Network::builtin()?,
    };
    if let Some(threads) = args.threads {
        network.set_threads(threads)?;
    }
    if let Some(library) = &args.onnxruntime {
        network.use_onnxruntime(library)?;
        ui.say(format!("inference on {}", network.engine()));
    }
    let dataset = Dataset::open(&args.dataset)?;
    let sequences = select_sequences(&dataset, &args.sequence)?;
    let jobs: Vec<Job> = sequences
        .iter()
        .flat_map(|seq| {
            seq.frames.iter().map(|frame| Job {
                sequence: seq.id(),
                frame,
            })
        })
        .collect();
    prepare_output_dir(&args.out, PREDICT_MARKER, "predict")?;
    let info = network.info().clone();
    let marker = |complete: bool, frames: usize| {
        serde_json::json!({
            "kind": "stemmark-predict",
            "complete": complete,
            "model": network.origin(),
            "downsample": info.downsample,
            "sigma_px": info.sigma_px,
            "score_cut_off": network.score_cut_off().map(|c| c.score),
            "score_cut_off_from": network.score_cut_off().map(|c| c.from.clone()),
            "frames": frames,
        })
    };
    // Written first, so that a run cut short can be rerun into the same folder.
    write_marker(&args.out, PREDICT_MARKER, &marker(false, 0))?;
    let bar = ui.progress(jobs.len(), "predict");
    let network = &network;
    let total = std::thread::scope(|scope| -> Result<usize> {
        let (to_infer, inputs) = sync_channel::<(usize, Result<StackedImage>)>(2);
        let (to_write, maps) = sync_channel::<(usize, Array2<f32>)>(2);
        let jobs = &jobs;
        scope.spawn(move || {
            for (i, job) in jobs.iter().enumerate() {
                let input = load_frame_image(job.frame)
                    .map_err(anyhow::Error::from)
                    .and_then(|image| {
                        network.prepare(&image).with_context(|| {
                            format!("frame {} of {}", job.frame.name, job.sequence)
                        })
                    });
                if to_infer.send((i, input)).is_err() {
                    break;
                }
            }
        });
        let writer = scope.spawn(move || -> Result<usize> {
            let mut seps = 0;
            for (i, map) in maps {
                let job = jobs.get(i).ok_or_else(|| anyhow!("no job {i}"))?;
                seps += write_frame(args, network, job, &map)?;
                bar.inc(1);
            }
            bar.finish_and_clear();
            Ok(seps)
        });
        for (i, input) in inputs {
            let map = network.infer(&input?)?;
            if to_write.send((i, map)).is_err() {
                break;
            }
        }
        drop(to_write);
        writer
            .join()
            .map_err(|_| anyhow!("the thread writing predictions died"))?
    })?;
    write_marker(&args.out, PREDICT_MARKER, &marker(true, jobs.len()))?;
    finish_output_dir(&args.out, "predict")?;
    ui.say(format!(
        "found {total} SEPs in {} frames with {}; predictions in {}",
        jobs.len(),
        network.origin(),
        args.out.display()
    ));
    Ok(total)
}

/// Extracts the SEPs of one frame's map and writes its predictions file (and the map).
fn write_frame(
    args: &PredictArgs,
    network: &Network,
    job: &Job,
    map: &Array2<f32>,
) -> Result<usize> {
    let detections = network
        .extract(map)
        .with_context(|| format!("frame {} of {}", job.frame.name, job.sequence))?;
    let source = if args.save_maps {
        Some(write_map(&args.out, job.sequence, &job.frame.name, map)?)
    } else {
        None
    };
    let mut extra = crate::dataset::Extra::new();
    extra.insert("model".to_owned(), network.origin().into());
    let predictions = Predictions {
        schema_version: SCHEMA_VERSION,
        sequence: job.sequence.to_owned(),
        frame: job.frame.name.clone(),
        downsample: f64::from(network.info().downsample),
        source,
        seps: detections.iter().map(Detection::scored_sep).collect(),
        extra,
    };
    write_predictions(&args.out, &predictions)?;
    Ok(predictions.seps.len())
}
