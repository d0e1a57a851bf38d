//! A dataset's own models: `<dataset>/.stemmark/models/<name>/`, each a `stemmark train` folder
//! (`model.onnx`, `card.json`, `log.jsonl`). The workbench trains into it, lists it and switches
//! between its models; an unfinished training keeps its work beside the models as a dot-folder
//! (`.<name>.training`), which the list leaves out.

use std::path::{Path, PathBuf};

use super::card::{CARD_FILE, ModelCard};
use super::run::MODEL_FILE;
use crate::annotate::changes::STATE_DIR;

/// The models folder inside the dataset's state folder.
pub const MODELS_DIR: &str = "models";

/// Seconds per training step on the CPU when no model of the dataset tells better: `stemmark
/// train` of 40 real frames of 1296 × 966 px (32 trained, 8 held out) for 300 steps, the export
/// and three validations included, took 207 s on 2 cores of an AMD EPYC (1,000 steps: 578 s).
pub const DEFAULT_CPU_SECONDS_PER_STEP: f64 = 0.7;

/// `<dataset>/.stemmark/models`.
pub fn models_dir(dataset_root: &Path) -> PathBuf {
    dataset_root.join(STATE_DIR).join(MODELS_DIR)
}

/// One model of the dataset.
#[derive(Clone, Debug)]
pub struct DatasetModel {
    pub name: String,
    pub dir: PathBuf,
    /// Its card, or why it cannot be read.
    pub card: Result<ModelCard, String>,
}

impl DatasetModel {
    pub fn onnx(&self) -> PathBuf {
        self.dir.join(MODEL_FILE)
    }
}

/// The dataset's models with their cards, newest first (by the card's creation time, then
/// name). Folders without a `model.onnx` and dot-folders (unfinished trainings) are left out; a
/// folder that cannot be listed gives an empty list.
pub fn list_models(dataset_root: &Path) -> Vec<DatasetModel> {
    let dir = models_dir(dataset_root);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut models: Vec<DatasetModel> = entries
        .filter_map(Result::ok)
        .filter_map(|entry| {
            let name = entry.file_name().to_str()?.to_owned();
            let path = entry.path();
            if name.starts_with('.') || !path.join(MODEL_FILE).is_file() {
                return None;
            }
            let card_path = path.join(CARD_FILE);
            let card = std::fs::read(&card_path)
                .map_err(|e| format!("cannot read {}: {e}", card_path.display()))
                .and_then(|bytes| {
                    serde_json::from_slice::<ModelCard>(&bytes)
                        .map_err(|e| format!("{}: {e}", card_path.display()))
                });
            Some(DatasetModel {
                name,
                dir: path,
                card,
            })
        })
        .collect();
    models.sort_by(|a, b| {
        let created = |m: &DatasetModel| m.card.as_ref().map(|c| c.created.clone()).ok();
        created(b)
            .cmp(&created(a))
            .then_with(|| a.name.cmp(&b.name))
    });
    models
}

/// Unfinished trainings in the models folder: the names whose `.<name>.training` work folder is
/// there (cancelled or killed; `--resume` continues them).
pub fn unfinished_trainings(dataset_root: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(models_dir(dataset_root)) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_owned();
            let inner = name.strip_prefix('.')?.strip_suffix(".training")?;
            (!inner.is_empty()).then(|| inner.to_owned())
        })
        .collect();
    names.sort();
    names
}

/// A model name not taken yet in the dataset: `model-1`, `model-2`, ….
pub fn next_model_name(dataset_root: &Path) -> String {
    let dir = models_dir(dataset_root);
    (1..)
        .map(|i| format!("model-{i}"))
        .find(|name| !dir.join(name).exists() && !super::work_dir(&dir.join(name)).exists())
        .unwrap_or_else(|| "model".to_owned())
}

/// Why `name` cannot name a model folder, if it cannot: it must be one plain path component
/// (letters, digits, `-`, `_`, `.`, not starting with a dot), so a model never lands outside the
/// models folder.
pub fn check_model_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("the model needs a name".to_owned());
    }
    if name.starts_with('.') {
        return Err(format!("{name:?}: a model name may not start with a dot"));
    }
    if name.len() > 64 {
        return Err(format!("{name:?}: at most 64 characters"));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
    {
        return Err(format!(
            "{name:?}: {c:?} is not allowed (letters, digits, - _ and . only)"
        ));
    }
    Ok(())
}

/// How long `steps` steps would take on `device`, in seconds, and what the figure stands on:
/// the median seconds per step of the dataset's models trained on that device, or (on the CPU,
/// with none) [`DEFAULT_CPU_SECONDS_PER_STEP`].
pub fn estimate_seconds(
    models: &[DatasetModel],
    steps: u32,
    device: &str,
) -> Option<(f64, String)> {
    let mut rates: Vec<f64> = models
        .iter()
        .filter_map(|m| m.card.as_ref().ok())
        .filter(|c| c.device == device && c.steps > 0 && c.seconds.is_finite())
        .map(|c| c.seconds / f64::from(c.steps))
        .collect();
    rates.sort_by(f64::total_cmp);
    if let Some(&median) = rates.get(rates.len() / 2) {
        let basis = format!(
            "{:.2} s per step, the median of this dataset's {} on {device}",
            median,
            if rates.len() == 1 {
                "1 model".to_owned()
            } else {
                format!("{} models", rates.len())
            }
        );
        return Some((median * f64::from(steps), basis));
    }
    (device == "cpu").then(|| {
        (
            DEFAULT_CPU_SECONDS_PER_STEP * f64::from(steps),
            format!(
                "{DEFAULT_CPU_SECONDS_PER_STEP} s per step, measured on 2 CPU cores (more cores: \
                 faster)"
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_stay_one_plain_component() {
        for ok in ["model-1", "field_B.v2", "A"] {
            assert!(check_model_name(ok).is_ok(), "{ok}");
        }
        for bad in ["", ".hidden", "../x", "a/b", "a b", "/abs", "ü"] {
            assert!(check_model_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_list_leaves_out_unfinished_trainings_and_folders_without_a_model() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = models_dir(tmp.path());
        for name in ["model-1", ".model-2.training", "empty"] {
            std::fs::create_dir_all(dir.join(name)).unwrap();
        }
        std::fs::write(dir.join("model-1").join(MODEL_FILE), b"onnx").unwrap();
        let models = list_models(tmp.path());
        assert_eq!(models.len(), 1);
        assert_eq!(models[0].name, "model-1");
        assert!(models[0].card.is_err(), "no card.json: said, not hidden");
        assert_eq!(unfinished_trainings(tmp.path()), vec!["model-2".to_owned()]);
        assert_eq!(next_model_name(tmp.path()), "model-3");
    }

    #[test]
    fn the_estimate_says_what_it_stands_on() {
        let (secs, basis) = estimate_seconds(&[], 300, "cpu").unwrap();
        assert!((secs - 210.0).abs() < 1e-9, "300 steps at 0.7 s: {secs}");
        assert!(basis.contains("2 CPU cores"), "{basis}");
        assert!(estimate_seconds(&[], 300, "cuda").is_none());
    }
}
