//! The export writer: `.npy` samples and `manifest.jsonl`, or the plantcentroids layout; resumable.
//!
//! Layout of an `.npy` export:
//! ```text
//! <out>/export.json                      parameters, splits, counts, seed, schema version
//! <out>/manifest.jsonl                   one JSON line per sample, in plan order once complete
//! <out>/<split>/<id>.input.npy           uint8 or float32, (4, H, W): R, G, B, NIR
//! <out>/<split>/<id>.gt.npy              float32 (H, W): the ground-truth likelihood
//! <out>/<split>/<id>.mask.npy            uint8 (H, W): 1 where the pixel comes from the frame
//! ```
//! Plantcentroids (`Format::Plantcentroids`): `<out>/<split>/<A_W4>/rgb_undistorted/<frame>.png`
//! and `nir/<frame>.png` (the source files, copied byte for byte) and `label_sparse/<frame>.png`
//! (8-bit gray, 255 at pixel (⌊y⌋, ⌊x⌋) of every certain SEP, 0 elsewhere). That layout
//! **quantises**: a reader takes each SEP to the centre of its pixel (⌊x⌋ + 0.5, ⌊y⌋ + 0.5), so a
//! SEP moves by up to 0.71 px, two SEPs in one pixel become one, and uncertain plants and classes
//! are lost (they stay in `manifest.jsonl`, which holds the exact SEPs).
//!
//! **Resumable and atomic.** Every file is written atomically (a temporary file renamed into
//! place; sample files are not flushed to disk one by one, which would bound the speed by the
//! disk's sync latency: [`crate::dataset::io::write_atomic_unsynced`]); a sample's manifest line,
//! with the byte size of each file, is appended only after its files exist, so a sample is
//! complete exactly when its line is in the manifest. A rerun with the same plan keeps the
//! complete samples (lines that parse, whose files exist with the recorded sizes and whose
//! frame's annotation is unchanged: `annotation_crc`), drops a torn last line and leftover
//! temporary files, and writes the rest. Sample files are flushed to disk by a thread of their
//! own as they are written; once every sample is written and flushed, the manifest is rewritten
//! in plan order and `export.json` marked complete, so an
//! interrupted and resumed export ends byte for byte equal to an uninterrupted one. An output
//! folder that exists with other content, or with an export of other parameters, is refused.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Mutex, mpsc};

use ndarray::{ArrayView2, ArrayView3};
use ndarray_npy::WriteNpyExt;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::io::{write_atomic, write_atomic_unsynced};
use crate::dataset::{FrameAnnotation, load_frame_image};
use crate::export::ExportError;
use crate::export::augment::{
    AugmentParams, SampleSpec, Transform, downsample_stack, render_sample, sample_specs, to_u8,
};
use crate::export::plan::{ExportPlan, Format, InputDtype, LeftOut, PlannedFrame, Split};
use crate::ground_truth::CUTOFF_SIGMAS;

pub const EXPORT_FILE: &str = "export.json";
pub const MANIFEST_FILE: &str = "manifest.jsonl";
/// Version of `export.json` and the manifest's lines.
pub const EXPORT_SCHEMA_VERSION: u32 = 1;
const EXPORT_KIND: &str = "stemmark-export";
/// Context SEPs: outside the crop, within this many sigmas of its border (DESIGN §4.5).
pub const CONTEXT_SIGMAS: f64 = 4.0;

/// One SEP of a manifest line, in sample pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestSep {
    pub x: f64,
    pub y: f64,
    pub class: String,
    pub plant_id: u64,
}

/// One line of `manifest.jsonl`: one sample.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestLine {
    pub id: String,
    pub split: Split,
    pub sequence: String,
    pub frame: String,
    /// Paths relative to the export folder, `/`-separated: `input`, `gt`, `mask` (npy) or
    /// `rgb`, `nir`, `label` (plantcentroids).
    pub files: BTreeMap<String, String>,
    /// The byte size of each of `files`: a rerun redoes a sample whose files differ in size
    /// (sample files are written atomically but not flushed to disk one by one).
    #[serde(default)]
    pub file_bytes: BTreeMap<String, u64>,
    /// CRC-32 (hex) of the source frame's plants when the sample was made: a rerun redoes the
    /// samples of a frame whose annotation changed since.
    #[serde(default)]
    pub annotation_crc: String,
    /// [width, height] of the sample, in pixels.
    pub size: [u32; 2],
    pub rotation_deg: f64,
    pub mirrored: bool,
    pub crop: u32,
    /// Full-resolution source pixels → sample pixels, acting on (x, y, 1).
    pub transform: [[f64; 3]; 3],
    /// Certain SEPs inside the sample (borders included).
    pub seps: Vec<ManifestSep>,
    /// Certain SEPs outside it, within 4σ of its border.
    pub context_seps: Vec<ManifestSep>,
    /// Certain SEPs farther than 4σ but within the ground truth's reach (5.68σ, where the
    /// likelihood falls below 1e-7): with `seps` and `context_seps`, exactly the SEPs the
    /// ground truth depends on.
    pub outer_context_seps: Vec<ManifestSep>,
    /// Uncertain SEPs inside the sample or within 4σ of its border: not in the ground truth.
    pub uncertain_seps: Vec<ManifestSep>,
    /// Share of valid (mask 1) pixels.
    pub valid_fraction: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct SplitDescription {
    split: Split,
    sequences: Vec<String>,
    frames: usize,
    samples: usize,
}

/// `export.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct ExportDescription {
    schema_version: u32,
    kind: String,
    dataset: String,
    format: Format,
    dtype: InputDtype,
    include_unfinished: bool,
    augment: AugmentParams,
    context_sigmas: f64,
    samples: usize,
    bytes_per_sample: u64,
    splits: Vec<SplitDescription>,
    left_out: Vec<LeftOut>,
    complete: bool,
}

impl ExportDescription {
    fn of(plan: &ExportPlan) -> Self {
        Self {
            schema_version: EXPORT_SCHEMA_VERSION,
            kind: EXPORT_KIND.to_owned(),
            dataset: plan.dataset_name.clone(),
            format: plan.options.format,
            dtype: plan.options.dtype,
            include_unfinished: plan.options.include_unfinished,
            augment: plan.options.augment.clone(),
            context_sigmas: CONTEXT_SIGMAS,
            samples: plan.total_samples(),
            bytes_per_sample: match plan.options.format {
                Format::Npy => plan.bytes_per_sample(),
                Format::Plantcentroids => 0,
            },
            splits: plan
                .splits
                .iter()
                .map(|s| SplitDescription {
                    split: s.split,
                    sequences: s.sequences.clone(),
                    frames: s.frames.len(),
                    samples: plan.sample_count(s.split),
                })
                .collect(),
            left_out: plan.left_out.clone(),
            complete: false,
        }
    }
}

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ExportSummary {
    /// Samples written by this run.
    pub written: usize,
    /// Samples found complete from an earlier run.
    pub skipped: usize,
    pub total: usize,
}

struct Context<'a> {
    plan: &'a ExportPlan,
    out: &'a Path,
    done_ids: HashMap<String, String>,
    new_lines: Mutex<Vec<(usize, String)>>,
    manifest: Mutex<std::fs::File>,
    done: AtomicUsize,
    written: AtomicUsize,
    total: usize,
    progress: &'a (dyn Fn(usize, usize) + Sync),
    cancel: &'a AtomicBool,
    flusher: Flusher,
}

impl Context<'_> {
    /// Writes one file of a sample (atomically, not flushed: see [`write_atomic_unsynced`]),
    /// hands it to the flusher and returns its size for the manifest.
    fn write_file(&self, path: &Path, bytes: &[u8]) -> Result<u64, ExportError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|source| ExportError::Write {
                path: dir.to_owned(),
                source,
            })?;
        }
        write_atomic_unsynced(path, bytes).map_err(|source| ExportError::Write {
            path: path.to_owned(),
            source,
        })?;
        self.flusher.flush(path.to_owned());
        Ok(bytes.len() as u64)
    }

    fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        (self.progress)(done, self.total);
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    fn record(&self, order: usize, line: &ManifestLine) -> Result<(), ExportError> {
        let path = self.out.join(MANIFEST_FILE);
        let text = serde_json::to_string(line).map_err(|e| ExportError::Encode {
            what: "a manifest line",
            message: e.to_string(),
            path: path.clone(),
        })?;
        {
            let mut file = self.manifest.lock().map_err(|_| ExportError::Write {
                path: path.clone(),
                source: std::io::Error::other("a writer thread panicked"),
            })?;
            writeln!(file, "{text}")
                .and_then(|()| file.flush())
                .map_err(|source| ExportError::Write {
                    path: path.clone(),
                    source,
                })?;
        }
        if let Ok(mut lines) = self.new_lines.lock() {
            lines.push((order, text));
        }
        self.written.fetch_add(1, Ordering::Relaxed);
        self.tick();
        Ok(())
    }
}

/// Runs (or resumes) the export of `plan` into `out`, in parallel over frames.
///
/// `progress(done, total)` is called after each sample (skipped ones included), from worker
/// threads. Setting `cancel` stops the run after the samples in flight; it returns
/// [`ExportError::Cancelled`] and a rerun completes the export. See the module docs for the
/// layout and the resume rules.
pub fn run_export(
    plan: &ExportPlan,
    out: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<ExportSummary, ExportError> {
    let description = ExportDescription::of(plan);
    let order = sample_order(plan);
    prepare_output(out, &description)?;
    remove_temp_files(out);
    let manifest_path = out.join(MANIFEST_FILE);
    let crcs: HashMap<(String, String), String> = plan
        .frames()
        .map(|(_, f)| {
            (
                (f.sequence.clone(), f.frame.name.clone()),
                annotation_crc(&f.annotation),
            )
        })
        .collect();
    let flusher = Flusher::spawn(out)?;
    let done_ids = read_complete_lines(out, &manifest_path, &order, &crcs, &flusher)?;
    // Rewrite the manifest with the complete lines only (drops a torn last line).
    write_manifest(&manifest_path, &done_ids, &order)?;
    let manifest = std::fs::OpenOptions::new()
        .append(true)
        .open(&manifest_path)
        .map_err(|source| ExportError::Write {
            path: manifest_path.clone(),
            source,
        })?;
    for split in &plan.splits {
        let dir = out.join(split.split.name());
        std::fs::create_dir_all(&dir).map_err(|source| ExportError::Write { path: dir, source })?;
    }
    let skipped = done_ids.len();
    let ctx = Context {
        plan,
        out,
        done_ids,
        new_lines: Mutex::new(Vec::new()),
        manifest: Mutex::new(manifest),
        done: AtomicUsize::new(0),
        written: AtomicUsize::new(0),
        total: plan.total_samples(),
        progress,
        cancel,
        flusher,
    };
    let frames: Vec<(usize, Split, &PlannedFrame)> = plan
        .frames()
        .enumerate()
        .map(|(i, (split, frame))| (i, split, frame))
        .collect();
    frames
        .par_iter()
        .try_for_each(|&(i, split, frame)| match plan.options.format {
            Format::Npy => export_frame_npy(&ctx, i, split, frame),
            Format::Plantcentroids => export_frame_plantcentroids(&ctx, i, split, frame),
        })?;
    if ctx.cancelled() && ctx.done.load(Ordering::Relaxed) < ctx.total {
        return Err(ExportError::Cancelled {
            path: out.to_owned(),
        });
    }
    let written = ctx.written.load(Ordering::Relaxed);
    let mut all = ctx.done_ids;
    let new_lines = ctx.new_lines.into_inner().unwrap_or_default();
    let id_of_order: HashMap<usize, &String> = order.iter().map(|(id, &o)| (o, id)).collect();
    for (o, text) in new_lines {
        if let Some(id) = id_of_order.get(&o) {
            all.insert((*id).clone(), text);
        }
    }
    drop(ctx.manifest);
    ctx.flusher.finish()?;
    write_manifest(&manifest_path, &all, &order)?;
    let complete = ExportDescription {
        complete: true,
        ..description
    };
    write_description(out, &complete)?;
    Ok(ExportSummary {
        written,
        skipped,
        total: plan.total_samples(),
    })
}

/// Flushes the sample files to disk on a thread of its own while the export computes (they are
/// written unsynced for speed), so that marking the export complete, which must not reach the
/// disk before the data it vouches for, waits only for the last few files.
struct Flusher {
    tx: Option<mpsc::Sender<PathBuf>>,
    handle: Option<std::thread::JoinHandle<Result<(), ExportError>>>,
}

impl Flusher {
    fn spawn(out: &Path) -> Result<Self, ExportError> {
        let (tx, rx) = mpsc::channel::<PathBuf>();
        let handle = std::thread::Builder::new()
            .name("stemmark-flush".to_owned())
            .spawn(move || {
                let mut first_error = None;
                let mut folders = std::collections::BTreeSet::new();
                for path in rx {
                    let synced = std::fs::File::open(&path).and_then(|f| f.sync_all());
                    if let Err(source) = synced
                        && first_error.is_none()
                    {
                        first_error = Some(ExportError::Write {
                            path: path.clone(),
                            source,
                        });
                    }
                    if let Some(dir) = path.parent() {
                        folders.insert(dir.to_path_buf());
                    }
                }
                // Make the renames durable. Folders cannot be opened for syncing everywhere;
                // where they can't, the renames are still atomic.
                for folder in folders {
                    if let Ok(d) = std::fs::File::open(&folder) {
                        let _ = d.sync_all();
                    }
                }
                first_error.map_or(Ok(()), Err)
            })
            .map_err(|source| ExportError::Write {
                path: out.to_owned(),
                source,
            })?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
        })
    }

    fn flush(&self, path: PathBuf) {
        if let Some(tx) = &self.tx {
            // The thread only stops after `finish`; a send cannot fail before.
            let _ = tx.send(path);
        }
    }

    /// Waits until every file handed over is on disk.
    fn finish(mut self) -> Result<(), ExportError> {
        drop(self.tx.take());
        match self.handle.take() {
            Some(handle) => handle.join().unwrap_or_else(|_| {
                Err(ExportError::Write {
                    path: PathBuf::new(),
                    source: std::io::Error::other("the flushing thread panicked"),
                })
            }),
            None => Ok(()),
        }
    }
}

/// Every sample id of the plan and its position in the export's order.
fn sample_order(plan: &ExportPlan) -> HashMap<String, usize> {
    let mut order = HashMap::new();
    let per_frame = plan.samples_per_frame();
    for (i, (_, f)) in plan.frames().enumerate() {
        match plan.options.format {
            Format::Npy => {
                let a = &f.annotation.image;
                for spec in sample_specs(
                    &plan.options.augment,
                    &f.sequence,
                    &f.frame.name,
                    a.width,
                    a.height,
                ) {
                    order.insert(
                        spec.sample_id(&f.sequence, &f.frame.name),
                        i * per_frame + spec.index,
                    );
                }
            }
            Format::Plantcentroids => {
                order.insert(frame_id(f), i);
            }
        }
    }
    order
}

/// The CRC-32 of what a frame's samples are made from: its image size and plants.
fn annotation_crc(annotation: &FrameAnnotation) -> String {
    let bytes = serde_json::to_vec(&(&annotation.image, &annotation.plants)).unwrap_or_default();
    format!("{:08x}", crc32fast::hash(&bytes))
}

fn frame_id(f: &PlannedFrame) -> String {
    format!("{}_{}", f.sequence, f.frame.name)
}

/// Checks the output folder: new, empty, or an export of the same plan (to resume). Writes the
/// incomplete `export.json` for a new export.
fn prepare_output(out: &Path, description: &ExportDescription) -> Result<(), ExportError> {
    let write_err = |source| ExportError::Write {
        path: out.to_owned(),
        source,
    };
    if out.exists() && !out.is_dir() {
        return Err(ExportError::ForeignOutput {
            path: out.to_owned(),
            found: "a file, not a folder".to_owned(),
        });
    }
    std::fs::create_dir_all(out).map_err(write_err)?;
    let entries: Vec<String> = std::fs::read_dir(out)
        .map_err(|source| ExportError::Read {
            path: out.to_owned(),
            source,
        })?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    if entries.is_empty() {
        return write_description(out, description);
    }
    let path = out.join(EXPORT_FILE);
    let existing: Option<serde_json::Value> = std::fs::read(&path)
        .ok()
        .and_then(|bytes| serde_json::from_slice(&bytes).ok())
        .filter(|v: &serde_json::Value| {
            v.get("kind").and_then(|k| k.as_str()) == Some(EXPORT_KIND)
        });
    let Some(mut existing) = existing else {
        let mut shown: Vec<String> = entries.into_iter().collect();
        shown.sort();
        let more = shown.len().saturating_sub(3);
        shown.truncate(3);
        let mut found = shown.join(", ");
        if more > 0 {
            found.push_str(&format!(" and {more} more"));
        }
        return Err(ExportError::ForeignOutput {
            path: out.to_owned(),
            found,
        });
    };
    let mut wanted = serde_json::to_value(description).map_err(|e| ExportError::Encode {
        what: "export.json",
        message: e.to_string(),
        path: path.clone(),
    })?;
    for v in [&mut existing, &mut wanted] {
        if let Some(map) = v.as_object_mut() {
            map.remove("complete");
        }
    }
    if existing != wanted {
        let what = wanted
            .as_object()
            .and_then(|w| {
                w.iter()
                    .find(|(k, v)| existing.get(k.as_str()) != Some(v))
                    .map(|(k, _)| k.clone())
            })
            .unwrap_or_else(|| "the file".to_owned());
        return Err(ExportError::DifferentExport {
            path: out.to_owned(),
            what,
        });
    }
    Ok(())
}

fn write_description(out: &Path, description: &ExportDescription) -> Result<(), ExportError> {
    let path = out.join(EXPORT_FILE);
    crate::dataset::io::write_json_atomic(&path, description)
        .map_err(|source| ExportError::Write { path, source })
}

/// Removes temporary files an interrupted atomic write left behind (in the output folder and
/// two levels of folders below it).
fn remove_temp_files(dir: &Path) {
    fn walk(dir: &Path, depth: u32) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.filter_map(|e| e.ok()) {
            let path = entry.path();
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if path.is_dir() {
                if depth < 3 {
                    walk(&path, depth + 1);
                }
            } else if name.starts_with(".stemmark-") && name.ends_with(".tmp") {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
    walk(dir, 0);
}

/// The manifest's lines that describe a complete sample of this plan: they parse, their id is
/// in the plan, their files exist with the sizes the line records, and their frame's annotation
/// is the one they were made from. Keyed by id. Their files go to `flusher`.
fn read_complete_lines(
    out: &Path,
    manifest: &Path,
    order: &HashMap<String, usize>,
    crcs: &HashMap<(String, String), String>,
    flusher: &Flusher,
) -> Result<HashMap<String, String>, ExportError> {
    let text = match std::fs::read(manifest) {
        Ok(bytes) => String::from_utf8_lossy(&bytes).into_owned(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(source) => {
            return Err(ExportError::Read {
                path: manifest.to_owned(),
                source,
            });
        }
    };
    let mut lines = HashMap::new();
    for raw in text.lines() {
        let Ok(line) = serde_json::from_str::<ManifestLine>(raw) else {
            continue;
        };
        let files_exist = line.files.iter().all(|(key, f)| {
            std::fs::metadata(out.join(f)).is_ok_and(|m| {
                m.is_file() && line.file_bytes.get(key).is_none_or(|&n| m.len() == n)
            })
        });
        let current = crcs
            .get(&(line.sequence.clone(), line.frame.clone()))
            .is_some_and(|crc| *crc == line.annotation_crc);
        if files_exist && current && order.contains_key(&line.id) {
            // Kept from an earlier run: flushed too before the export is marked complete.
            for f in line.files.values() {
                flusher.flush(out.join(f));
            }
            lines.insert(line.id, raw.to_owned());
        }
    }
    Ok(lines)
}

/// Writes the manifest atomically, lines in plan order.
fn write_manifest(
    path: &Path,
    lines: &HashMap<String, String>,
    order: &HashMap<String, usize>,
) -> Result<(), ExportError> {
    let mut sorted: Vec<(usize, &String)> = lines
        .iter()
        .map(|(id, text)| (order.get(id).copied().unwrap_or(usize::MAX), text))
        .collect();
    sorted.sort();
    let mut bytes = Vec::new();
    for (_, text) in sorted {
        bytes.extend_from_slice(text.as_bytes());
        bytes.push(b'\n');
    }
    write_atomic(path, &bytes).map_err(|source| ExportError::Write {
        path: path.to_owned(),
        source,
    })
}

fn export_frame_npy(
    ctx: &Context,
    frame_index: usize,
    split: Split,
    pf: &PlannedFrame,
) -> Result<(), ExportError> {
    let params = &ctx.plan.options.augment;
    let size = pf.annotation.image;
    let specs = sample_specs(
        params,
        &pf.sequence,
        &pf.frame.name,
        size.width,
        size.height,
    );
    let ids: Vec<String> = specs
        .iter()
        .map(|s| s.sample_id(&pf.sequence, &pf.frame.name))
        .collect();
    let todo = ids
        .iter()
        .filter(|id| !ctx.done_ids.contains_key(*id))
        .count();
    for _ in 0..specs.len() - todo {
        ctx.tick();
    }
    if todo == 0 || ctx.cancelled() {
        return Ok(());
    }
    let image = load_frame_image(&pf.frame)?;
    let stacked = downsample_stack(&image, params.downsample);
    let certain = pf.annotation.certain_seps();
    let split_dir = ctx.out.join(split.name());
    let per_frame = ctx.plan.samples_per_frame();
    for (spec, id) in specs.iter().zip(&ids) {
        if ctx.done_ids.contains_key(id) {
            continue;
        }
        if ctx.cancelled() {
            return Ok(());
        }
        let sample = render_sample(&stacked, spec, &certain, params).map_err(|source| {
            ExportError::GroundTruth {
                sample: id.clone(),
                source,
            }
        })?;
        let side = sample.size;
        let input_path = split_dir.join(format!("{id}.input.npy"));
        let input_bytes = match ctx.plan.options.dtype {
            InputDtype::Uint8 => {
                let values: Vec<u8> = sample.input.iter().map(|&v| to_u8(v)).collect();
                npy_bytes(
                    ArrayView3::from_shape((4, side, side), &values[..]),
                    &input_path,
                )?
            }
            InputDtype::Float32 => npy_bytes(
                ArrayView3::from_shape((4, side, side), &sample.input[..]),
                &input_path,
            )?,
        };
        let input_len = ctx.write_file(&input_path, &input_bytes)?;
        drop(input_bytes);
        let gt_path = split_dir.join(format!("{id}.gt.npy"));
        let gt_len = ctx.write_file(&gt_path, &npy_bytes(Ok(sample.gt.view()), &gt_path)?)?;
        let mask_path = split_dir.join(format!("{id}.mask.npy"));
        let valid = sample.mask.iter().filter(|&&m| m == 1).count();
        let mask_bytes = npy_bytes(
            ArrayView2::from_shape((side, side), &sample.mask[..]),
            &mask_path,
        )?;
        let mask_len = ctx.write_file(&mask_path, &mask_bytes)?;
        let rel = |suffix: &str| format!("{}/{id}.{suffix}.npy", split.name());
        let files = BTreeMap::from([
            ("input".to_owned(), rel("input")),
            ("gt".to_owned(), rel("gt")),
            ("mask".to_owned(), rel("mask")),
        ]);
        let mut line = manifest_line(
            id,
            split,
            pf,
            spec,
            files,
            params,
            valid as f64 / (side * side).max(1) as f64,
        );
        line.file_bytes = BTreeMap::from([
            ("input".to_owned(), input_len),
            ("gt".to_owned(), gt_len),
            ("mask".to_owned(), mask_len),
        ]);
        ctx.record(frame_index * per_frame + spec.index, &line)?;
    }
    Ok(())
}

/// The manifest line of one sample: its SEPs sorted into inside, context, outer context and
/// uncertain by their distance to the sample's square [0, S]².
fn manifest_line(
    id: &str,
    split: Split,
    pf: &PlannedFrame,
    spec: &SampleSpec,
    files: BTreeMap<String, String>,
    params: &AugmentParams,
    valid_fraction: f64,
) -> ManifestLine {
    let side = f64::from(params.crop_size);
    let mut line = ManifestLine {
        id: id.to_owned(),
        split,
        sequence: pf.sequence.clone(),
        frame: pf.frame.name.clone(),
        files,
        file_bytes: BTreeMap::new(),
        annotation_crc: annotation_crc(&pf.annotation),
        size: [params.crop_size, params.crop_size],
        rotation_deg: spec.angle_deg,
        mirrored: spec.mirrored,
        crop: spec.crop,
        transform: spec.transform.matrix,
        seps: Vec::new(),
        context_seps: Vec::new(),
        outer_context_seps: Vec::new(),
        uncertain_seps: Vec::new(),
        valid_fraction,
    };
    let context = CONTEXT_SIGMAS * params.sigma_px;
    let reach = CUTOFF_SIGMAS * params.sigma_px;
    for plant in &pf.annotation.plants {
        let s = spec.transform.apply(plant.sep_point());
        let dx = (-s.x).max(s.x - side).max(0.0);
        let dy = (-s.y).max(s.y - side).max(0.0);
        let distance = dx.hypot(dy);
        let sep = ManifestSep {
            x: s.x,
            y: s.y,
            class: plant.class.clone(),
            plant_id: plant.id,
        };
        let list = if plant.uncertain {
            (distance <= context).then_some(&mut line.uncertain_seps)
        } else if distance == 0.0 {
            Some(&mut line.seps)
        } else if distance <= context {
            Some(&mut line.context_seps)
        } else if distance <= reach {
            Some(&mut line.outer_context_seps)
        } else {
            None
        };
        if let Some(list) = list {
            list.push(sep);
        }
    }
    line
}

fn npy_bytes<A, D>(
    array: Result<ndarray::ArrayView<'_, A, D>, ndarray::ShapeError>,
    path: &Path,
) -> Result<Vec<u8>, ExportError>
where
    A: ndarray_npy::WritableElement,
    D: ndarray::Dimension,
{
    let encode = |message: String| ExportError::Encode {
        what: "a .npy array",
        message,
        path: path.to_owned(),
    };
    let array = array.map_err(|e| encode(e.to_string()))?;
    let mut bytes = Vec::with_capacity(array.len() * std::mem::size_of::<A>() + 128);
    array
        .write_npy(&mut bytes)
        .map_err(|e| encode(e.to_string()))?;
    Ok(bytes)
}

/// The folder name of a sequence in the plantcentroids layout: `A-W4` → `A_W4`.
fn plantcentroids_folder(sequence: &str) -> String {
    sequence.replace('-', "_")
}

/// The plantcentroids label image of a frame: 255 at (⌊y⌋, ⌊x⌋) of every certain SEP (clamped
/// into the image: a SEP on the right or bottom border goes to the last pixel).
pub fn sparse_label(annotation: &FrameAnnotation) -> image::GrayImage {
    let (w, h) = (annotation.image.width, annotation.image.height);
    let mut label = image::GrayImage::new(w, h);
    for p in annotation.certain_seps() {
        let x = (p.x.floor().max(0.0) as u32).min(w.saturating_sub(1));
        let y = (p.y.floor().max(0.0) as u32).min(h.saturating_sub(1));
        if let Some(px) = label.get_pixel_mut_checked(x, y) {
            px.0 = [255];
        }
    }
    label
}

fn export_frame_plantcentroids(
    ctx: &Context,
    frame_index: usize,
    split: Split,
    pf: &PlannedFrame,
) -> Result<(), ExportError> {
    let id = frame_id(pf);
    if ctx.done_ids.contains_key(&id) {
        ctx.tick();
        return Ok(());
    }
    if ctx.cancelled() {
        return Ok(());
    }
    let folder = format!("{}/{}", split.name(), plantcentroids_folder(&pf.sequence));
    let file = |sub: &str| format!("{folder}/{sub}/{}.png", pf.frame.name);
    let files = BTreeMap::from([
        ("rgb".to_owned(), file("rgb_undistorted")),
        ("nir".to_owned(), file("nir")),
        ("label".to_owned(), file("label_sparse")),
    ]);
    let mut file_bytes = BTreeMap::new();
    for (key, source) in [("rgb", &pf.frame.rgb), ("nir", &pf.frame.nir)] {
        let bytes = std::fs::read(source).map_err(|source_err| ExportError::Read {
            path: source.clone(),
            source: source_err,
        })?;
        if let Some(rel) = files.get(key) {
            file_bytes.insert(key.to_owned(), ctx.write_file(&ctx.out.join(rel), &bytes)?);
        }
    }
    let label_rel = files.get("label").cloned().unwrap_or_default();
    let label_path = ctx.out.join(&label_rel);
    let mut png = Vec::new();
    sparse_label(&pf.annotation)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| ExportError::Encode {
            what: "a label image",
            message: e.to_string(),
            path: label_path.clone(),
        })?;
    file_bytes.insert("label".to_owned(), ctx.write_file(&label_path, &png)?);
    let a = &pf.annotation;
    let mut line = ManifestLine {
        id: id.clone(),
        split,
        sequence: pf.sequence.clone(),
        frame: pf.frame.name.clone(),
        files,
        file_bytes,
        annotation_crc: annotation_crc(a),
        size: [a.image.width, a.image.height],
        rotation_deg: 0.0,
        mirrored: false,
        crop: 0,
        transform: Transform::IDENTITY.matrix,
        seps: Vec::new(),
        context_seps: Vec::new(),
        outer_context_seps: Vec::new(),
        uncertain_seps: Vec::new(),
        valid_fraction: 1.0,
    };
    for plant in &a.plants {
        let sep = ManifestSep {
            x: plant.sep[0],
            y: plant.sep[1],
            class: plant.class.clone(),
            plant_id: plant.id,
        };
        if plant.uncertain {
            line.uncertain_seps.push(sep);
        } else {
            line.seps.push(sep);
        }
    }
    ctx.record(frame_index, &line)
}

/// Where a sample's files go (for callers that want to look at one).
pub fn sample_path(out: &Path, split: Split, id: &str, kind: &str) -> PathBuf {
    out.join(split.name()).join(format!("{id}.{kind}.npy"))
}
