//! Running a training: the export, the training package as a child process, its log read for
//! progress, and the model folder written whole, then renamed into place.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::card::{CARD_FILE, CARD_KIND, CheckpointScore, FrameCounts, ModelCard};
use super::python::{check_python, cpu_model, find_python};
use super::{
    Device, StartModel, TrainError, TrainOptions, TrainPlan, crop_side, plan, sample_side, work_dir,
};
use crate::dataset::Dataset;
use crate::export::{AugmentParams, ExportOptions, Format, InputDtype, SplitSpec};
use crate::network::{BUILTIN_ONNX, Network};

/// Where a training is, for a progress bar or the workbench's job.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    /// `exporting`, `starting`, `training`, `writing`.
    pub phase: String,
    /// Samples exported, or steps trained.
    pub done: u64,
    pub total: u64,
    /// The running loss at the last step.
    pub loss: Option<f64>,
    /// Every step's running loss so far, `(step, loss)`.
    pub losses: Vec<(u32, f64)>,
    /// The validations so far.
    pub checkpoints: Vec<CheckpointScore>,
}

/// What a finished training wrote.
#[derive(Clone, Debug)]
pub struct TrainOutcome {
    pub dir: PathBuf,
    pub card: ModelCard,
    pub plan: TrainPlan,
}

const EXPORT_DONE: &str = "export.done";
const LOG: &str = "log.jsonl";
const PYTHON_LOG: &str = "python.log";
pub const MODEL_FILE: &str = "model.onnx";

/// Trains as `options` say, calling `progress` as it goes; `cancel` stops the child at its next
/// step with a checkpoint (then `resume` continues). Returns the model folder's card.
pub fn train(
    options: &TrainOptions,
    progress: &mut dyn FnMut(&Progress),
    cancel: &AtomicBool,
) -> Result<TrainOutcome, TrainError> {
    let started = Instant::now();
    let dataset = Dataset::open(&options.dataset)?;
    let plan = plan(&dataset, options)?;
    let out = &options.out;
    if out.exists() {
        return Err(TrainError::Output {
            path: out.clone(),
            what: "already exists; a model is never overwritten: choose another --out".to_owned(),
        });
    }
    let work = work_dir(out);
    match (work.exists(), options.resume) {
        (true, false) => {
            return Err(TrainError::Output {
                path: work,
                what: "an interrupted training of this model is here: --resume continues it, or \
                       remove the folder to start again"
                    .to_owned(),
            });
        }
        (false, true) => {
            return Err(TrainError::Output {
                path: work,
                what: "--resume: no interrupted training of this model to continue".to_owned(),
            });
        }
        _ => {}
    }
    let (python, from) = find_python(options.python.as_deref());
    let check = check_python(&python, from, options.device)?;
    std::fs::create_dir_all(&work).map_err(|e| TrainError::io("cannot create", &work, e))?;

    // The start model, its sigma and downsampling.
    let (start_arg, start_info) = match &options.start {
        StartModel::Builtin => {
            let path = work.join("start.onnx");
            crate::dataset::io::write_atomic(&path, BUILTIN_ONNX)
                .map_err(|e| TrainError::io("cannot write", &path, e))?;
            (
                Some(path),
                Some(Network::builtin().map_err(|e| TrainError::Training(e.to_string()))?),
            )
        }
        StartModel::File(p) => {
            let abs = std::path::absolute(p).unwrap_or_else(|_| p.clone());
            if !abs.is_file() {
                return Err(TrainError::Output {
                    path: p.clone(),
                    what: "no such start model".to_owned(),
                });
            }
            let info = if abs
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("onnx"))
            {
                Some(Network::load(&abs).map_err(|e| TrainError::Training(e.to_string()))?)
            } else {
                None
            };
            (Some(abs), info)
        }
        StartModel::Scratch => (None, None),
    };
    let downsample = start_info.as_ref().map_or(2, |n| n.info().downsample);
    let sigma_px = options
        .sigma_px
        .or_else(|| start_info.as_ref().and_then(|n| n.info().sigma_px))
        .unwrap_or(dataset.meta.default_sigma_px);
    let sample = sample_side(plan.max_side, downsample);
    let crop = options.crop.unwrap_or_else(|| crop_side(sample));
    let lr = options
        .lr
        .unwrap_or(if start_arg.is_some() { 1e-3 } else { 2e-3 });

    // The export: the training frames whole, one unturned sample each.
    let export = work.join("export");
    if !work.join(EXPORT_DONE).is_file() {
        export_frames(
            &dataset, &plan, options, sample, downsample, sigma_px, &export, progress, cancel,
        )?;
        std::fs::write(work.join(EXPORT_DONE), b"")
            .map_err(|e| TrainError::io("cannot write", &work, e))?;
    }
    // Validation: other sequences of the dataset, or a dataset of the held-out frames.
    let (val_dataset, val_sequences) = if plan.held_out {
        let dir = work.join("val-frames");
        link_frames(&dataset, &plan, &dir)?;
        let mut seqs: Vec<String> = plan.val.iter().map(|f| f.sequence.clone()).collect();
        seqs.dedup();
        (dir, seqs)
    } else {
        (dataset.root.clone(), options.val.clone())
    };

    let val_every = options
        .val_every
        .unwrap_or_else(|| options.steps.div_ceil(3))
        .max(1);
    let exe = match &options.program {
        Some(program) => program.clone(),
        None => std::env::current_exe()
            .map_err(|e| TrainError::Training(format!("cannot tell this program's path: {e}")))?,
    };
    let mut cmd = Command::new(&check.python);
    cmd.args(["-m", "stemmark_train", "--data"])
        .arg(&export)
        .arg("--out")
        .arg(work.join(MODEL_FILE))
        .args(["--steps", &options.steps.to_string()])
        .args(["--batch", &options.batch.to_string()])
        .args(["--crop", &crop.to_string()])
        .args(["--lr", &lr.to_string()])
        .args(["--sigma", &sigma_px.to_string()])
        .args(["--seed", &options.seed.to_string()])
        .args(["--device", options.device.name()])
        .args([
            "--workers",
            if options.device == Device::Cuda {
                "2"
            } else {
                "1"
            },
        ])
        .args(["--threads", &options.threads.unwrap_or(1).to_string()])
        .arg("--checkpoint-dir")
        .arg(work.join("checkpoints"))
        .args(["--checkpoint-every", &val_every.to_string()])
        .args(["--val-every", &val_every.to_string()])
        .arg("--val-dataset")
        .arg(&val_dataset)
        .args(["--val-sequences", &val_sequences.join(",")])
        .arg("--stemmark")
        .arg(&exe)
        .arg("--log-json")
        .arg(work.join(LOG))
        .args(["--log-steps", "1", "--no-progress"])
        .args([
            "--description",
            &format!("stemmark train of {}", dataset.meta.name),
        ]);
    if let Some(start) = &start_arg {
        cmd.arg("--init").arg(start);
    }
    // A handful of finished frames still trains: each is drawn several times per pass (with
    // other crops and turns), enough to fill a batch.
    let repeats = options
        .batch
        .div_ceil(plan.train.len().max(1) as u32)
        .max(1);
    if repeats > 1 {
        cmd.args(["--repeats", &repeats.to_string()]);
    }
    if options.resume && work.join("checkpoints").join("last.pt").is_file() {
        cmd.arg("--resume");
    }
    let log_path = work.join(PYTHON_LOG);
    let child_log = File::options()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| TrainError::io("cannot write", &log_path, e))?;
    let child_err = child_log
        .try_clone()
        .map_err(|e| TrainError::io("cannot write", &log_path, e))?;
    let mut state = Progress {
        phase: "starting".to_owned(),
        total: u64::from(options.steps),
        ..Progress::default()
    };
    progress(&state);
    let child = cmd
        .stdin(Stdio::null())
        .stdout(child_log)
        .stderr(child_err)
        .spawn()
        .map_err(|e| TrainError::Python(format!("cannot start {}: {e}", check.python.display())))?;
    let status = follow(child, &work.join(LOG), &mut state, progress, cancel)?;
    if !status.success() {
        let last = last_lines(&log_path, 6);
        return Err(TrainError::Training(format!(
            "the training package stopped ({status}): {last} (all of it: {})",
            log_path.display()
        )));
    }

    state.phase = "writing".to_owned();
    progress(&state);
    // `follow` read the log to the child's end: its validations are all in `state`.
    let checkpoints = std::mem::take(&mut state.checkpoints);
    let best = checkpoints
        .iter()
        .filter(|c| c.mean_ap.is_finite())
        .max_by(|a, b| a.mean_ap.total_cmp(&b.mean_ap).then(b.step.cmp(&a.step)));
    let counts = |frames: &[super::PlannedFrame]| {
        let mut sequences = BTreeMap::new();
        for f in frames {
            *sequences.entry(f.sequence.clone()).or_insert(0) += 1;
        }
        FrameCounts {
            frames: frames.len(),
            sequences,
        }
    };
    let card = ModelCard {
        kind: CARD_KIND.to_owned(),
        schema_version: 1,
        name: out
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        created: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        dataset: dataset.meta.name.clone(),
        dataset_root: std::path::absolute(&dataset.root)
            .unwrap_or_else(|_| dataset.root.clone())
            .display()
            .to_string(),
        train: counts(&plan.train),
        validation: counts(&plan.val),
        validation_kind: if plan.held_out {
            "held-out frames"
        } else {
            "sequences"
        }
        .to_owned(),
        held_out_frames: if plan.held_out {
            plan.val
                .iter()
                .map(|f| format!("{}/{}", f.sequence, f.frame))
                .collect()
        } else {
            Vec::new()
        },
        start: options.start.describe(),
        steps: options.steps,
        batch: options.batch,
        crop,
        lr,
        seed: options.seed,
        sigma_px,
        downsample,
        chosen_step: best.map(|b| b.step),
        validation_ap: best.map(|b| b.mean_ap),
        score_cut_off: best.and_then(|b| b.score_cut_off),
        checkpoints: checkpoints.clone(),
        seconds: started.elapsed().as_secs_f64(),
        device: options.device.name().to_owned(),
        cpu: cpu_model(),
        gpu: if options.device == Device::Cuda {
            check.gpu.clone()
        } else {
            None
        },
        torch: check.torch.clone(),
        python: check.python.display().to_string(),
    };
    write_model_dir(out, &work, &card)?;
    // The export and the checkpoints are the bulk of the work folder; the model is written.
    let _ = std::fs::remove_dir_all(&work);
    Ok(TrainOutcome {
        dir: out.clone(),
        card,
        plan,
    })
}

#[allow(clippy::too_many_arguments)]
fn export_frames(
    dataset: &Dataset,
    plan: &TrainPlan,
    options: &TrainOptions,
    sample: u32,
    downsample: u32,
    sigma_px: f64,
    export: &Path,
    progress: &mut dyn FnMut(&Progress),
    cancel: &AtomicBool,
) -> Result<(), TrainError> {
    let mut sequences: Vec<String> = plan.train.iter().map(|f| f.sequence.clone()).collect();
    sequences.dedup();
    let spec = SplitSpec::new(Some(sequences), None, None);
    let export_options = ExportOptions {
        augment: AugmentParams {
            rotations: 1,
            mirrors: 1,
            crops: 1,
            crop_size: sample,
            downsample,
            sigma_px,
            seed: options.seed,
        },
        dtype: InputDtype::Uint8,
        format: Format::Npy,
        include_unfinished: false,
    };
    let mut export_plan = crate::export::plan(dataset, &spec, &export_options)?;
    // Held-out frames stay out of the training export.
    for split in &mut export_plan.splits {
        split.frames.retain(|f| {
            plan.train
                .iter()
                .any(|t| t.sequence == f.sequence && t.frame == f.frame.name)
        });
    }
    let total = export_plan.total_samples() as u64;
    progress(&Progress {
        phase: "exporting".to_owned(),
        total,
        ..Progress::default()
    });
    crate::export::run_export(&export_plan, export, &|_, _| {}, cancel)?;
    if cancel.load(Ordering::Relaxed) {
        return Err(TrainError::Cancelled { step: 0 });
    }
    Ok(())
}

/// A dataset of the held-out frames only, for the training package's validation (which runs
/// `stemmark predict` and `eval` on a dataset): their files hard-linked (copied where a link
/// cannot be made) under the same relative paths, with `dataset.json` and the sequences'
/// `sequence.json`.
fn link_frames(dataset: &Dataset, plan: &TrainPlan, dir: &Path) -> Result<(), TrainError> {
    let root = &dataset.root;
    let place = |from: &Path| -> Result<(), TrainError> {
        let Ok(rel) = from.strip_prefix(root) else {
            return Err(TrainError::Output {
                path: from.to_owned(),
                what: format!("is outside the dataset {}", root.display()),
            });
        };
        let to = dir.join(rel);
        if to.exists() || !from.exists() {
            return Ok(());
        }
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| TrainError::io("cannot create", parent, e))?;
        }
        let real = std::fs::canonicalize(from).unwrap_or_else(|_| from.to_owned());
        if std::fs::hard_link(&real, &to).is_err() {
            std::fs::copy(&real, &to).map_err(|e| TrainError::io("cannot copy", from, e))?;
        }
        Ok(())
    };
    place(&root.join("dataset.json"))?;
    for frame in &plan.val {
        let Some(seq) = dataset.sequence(&frame.sequence) else {
            continue;
        };
        place(&seq.dir.join("sequence.json"))?;
        if let Some(f) = seq.frames.iter().find(|f| f.name == frame.frame) {
            for p in [&f.rgb, &f.nir, &f.annotation] {
                place(p)?;
            }
        }
    }
    Ok(())
}

/// Waits for the child, reading its log for progress; on `cancel`, asks it to stop (SIGTERM:
/// it checkpoints and exits) and reports where it stopped.
fn follow(
    mut child: Child,
    log: &Path,
    state: &mut Progress,
    progress: &mut dyn FnMut(&Progress),
    cancel: &AtomicBool,
) -> Result<std::process::ExitStatus, TrainError> {
    let mut offset = 0u64;
    let mut asked = false;
    state.phase = "training".to_owned();
    loop {
        let finished = child
            .try_wait()
            .map_err(|e| TrainError::Training(format!("lost the training process: {e}")))?;
        if read_new(log, &mut offset, state) {
            progress(state);
        }
        if let Some(status) = finished {
            if asked {
                return Err(TrainError::Cancelled {
                    step: state.done as u32,
                });
            }
            return Ok(status);
        }
        if cancel.load(Ordering::Relaxed) && !asked {
            asked = true;
            stop_child(&child);
        }
        std::thread::sleep(Duration::from_millis(150));
    }
}

#[cfg(unix)]
fn stop_child(child: &Child) {
    use rustix::process::{Pid, Signal, kill_process};
    if let Some(pid) = i32::try_from(child.id()).ok().and_then(Pid::from_raw) {
        let _ = kill_process(pid, Signal::TERM);
    }
}

#[cfg(not(unix))]
fn stop_child(child: &Child) {
    let _ = child;
}

/// Reads the log's lines past `offset` into `state`; true when something new came.
fn read_new(log: &Path, offset: &mut u64, state: &mut Progress) -> bool {
    let Ok(mut file) = File::open(log) else {
        return false;
    };
    if file.seek(SeekFrom::Start(*offset)).is_err() {
        return false;
    }
    let mut reader = BufReader::new(file);
    let mut changed = false;
    let mut line = String::new();
    loop {
        line.clear();
        match reader.read_line(&mut line) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if !line.ends_with('\n') {
                    break; // the writer is mid-line: read it whole next time
                }
                *offset += n as u64;
                let Ok(value) = serde_json::from_str::<serde_json::Value>(&line) else {
                    continue;
                };
                changed |= apply(&value, state);
            }
        }
    }
    changed
}

fn apply(value: &serde_json::Value, state: &mut Progress) -> bool {
    match value.get("kind").and_then(|k| k.as_str()) {
        Some("step") => {
            let step = value.get("step").and_then(|s| s.as_u64()).unwrap_or(0);
            state.done = step;
            if let Some(total) = value.get("total").and_then(|t| t.as_u64()) {
                state.total = total;
            }
            let loss = value
                .get("running_loss")
                .and_then(|l| l.as_f64())
                .or_else(|| value.get("loss").and_then(|l| l.as_f64()));
            if let Some(loss) = loss {
                state.loss = Some(loss);
                state.losses.push((step as u32, loss));
            }
            true
        }
        Some("val") => {
            if let Some(c) = CheckpointScore::from_log(value) {
                state.checkpoints.retain(|k| k.step != c.step);
                state.checkpoints.push(c);
            }
            true
        }
        _ => false,
    }
}

fn last_lines(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join(" / ")
}

/// Writes `model.onnx`, `card.json` and `log.jsonl` into a folder beside `out`, then renames it
/// to `out`: the models folder never holds a half-written model.
fn write_model_dir(out: &Path, work: &Path, card: &ModelCard) -> Result<(), TrainError> {
    let partial = super::beside(out, "partial");
    if partial.exists() {
        std::fs::remove_dir_all(&partial)
            .map_err(|e| TrainError::io("cannot remove", &partial, e))?;
    }
    std::fs::create_dir_all(&partial).map_err(|e| TrainError::io("cannot create", &partial, e))?;
    let model = std::fs::read(work.join(MODEL_FILE))
        .map_err(|e| TrainError::io("the training wrote no model", &work.join(MODEL_FILE), e))?;
    let write = |name: &str, bytes: &[u8]| {
        let path = partial.join(name);
        crate::dataset::io::write_atomic(&path, bytes)
            .map_err(|e| TrainError::io("cannot write", &path, e))
    };
    write(MODEL_FILE, &model)?;
    write(LOG, &std::fs::read(work.join(LOG)).unwrap_or_default())?;
    let card_path = partial.join(CARD_FILE);
    crate::dataset::io::write_json_atomic(&card_path, card)
        .map_err(|e| TrainError::io("cannot write", &card_path, e))?;
    std::fs::rename(&partial, out)
        .map_err(|e| TrainError::io("cannot move the model into place", out, e))
}
