//! Inference on onnxruntime (the `onnxruntime` cargo feature, off by default), through the `ort`
//! crate with `load-dynamic`: nothing is downloaded at build time; the library is loaded at run
//! time from a path the user gives (`--onnxruntime LIB` or `STEMMARK_ONNXRUNTIME`), such as the
//! `libonnxruntime.so` inside the PyPI `onnxruntime` wheel. The model is still read and checked
//! against the contract by tract ([`super::Network::from_bytes`]), and tract stays the reference:
//! [`super::Network::use_onnxruntime`] refuses a library whose output on a trial input differs
//! from tract's.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::Tensor;

use super::error::NetworkError;

/// A model's onnxruntime session.
pub(super) struct OnnxRuntime {
    library: PathBuf,
    session: Mutex<Session>,
    /// Keeps the process's environment alive as long as the session.
    _environment: Environment,
}

impl std::fmt::Debug for OnnxRuntime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxRuntime")
            .field("library", &self.library)
            .finish_non_exhaustive()
    }
}

/// The onnxruntime library of this process and its environment. `ort` loads one library per
/// process, so a second, different path is refused rather than silently ignored.
static LOADED: Mutex<Option<(PathBuf, Environment)>> = Mutex::new(None);

fn environment(library: &Path) -> Result<Environment, String> {
    let mut loaded = LOADED.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((path, environment)) = loaded.as_ref() {
        if path == library {
            return Ok(environment.clone());
        }
        return Err(format!(
            "onnxruntime was already loaded from {} in this process, and only one library can be",
            path.display()
        ));
    }
    if !library.is_file() {
        return Err("no such file".to_owned());
    }
    let builder = ort::init_from(library).map_err(|e| e.to_string())?;
    let environment = builder
        .with_name("stemmark")
        .build()
        .map_err(|e| e.to_string())?;
    *loaded = Some((library.to_owned(), environment.clone()));
    Ok(environment)
}

impl OnnxRuntime {
    /// Loads `library` (once per process) and makes a session of the ONNX bytes on `threads`
    /// threads.
    pub(super) fn new(library: &Path, onnx: &[u8], threads: usize) -> Result<Self, NetworkError> {
        let refused = |reason: String| NetworkError::OnnxRuntime {
            library: library.to_owned(),
            reason,
        };
        let environment = environment(library).map_err(refused)?;
        let text = |e: ort::Error<ort::session::builder::SessionBuilder>| e.to_string();
        let session = Session::builder(&environment)
            .map_err(|e| refused(e.to_string()))?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| refused(text(e)))?
            .with_intra_threads(threads.max(1))
            .map_err(|e| refused(text(e)))?
            .with_inter_threads(1)
            .map_err(|e| refused(text(e)))?
            .commit_from_memory(onnx)
            .map_err(|e| refused(e.to_string()))?;
        Ok(Self {
            library: library.to_owned(),
            session: Mutex::new(session),
            _environment: environment,
        })
    }

    pub(super) fn library(&self) -> &Path {
        &self.library
    }

    /// Runs the session on a `[1, 4, ph, pw]` channel-planar input; returns the output's shape
    /// and values.
    pub(super) fn run(
        &self,
        input: Vec<f32>,
        ph: usize,
        pw: usize,
    ) -> Result<(Vec<usize>, Vec<f32>), String> {
        let tensor = Tensor::from_array(([1usize, 4, ph, pw], input)).map_err(|e| e.to_string())?;
        let mut session = self.session.lock().unwrap_or_else(PoisonError::into_inner);
        let outputs = session
            .run(ort::inputs![tensor])
            .map_err(|e| e.to_string())?;
        let first = outputs
            .into_iter()
            .next()
            .ok_or_else(|| "it returned no output".to_owned())?;
        let (shape, values) = first
            .1
            .try_extract_tensor::<f32>()
            .map_err(|e| e.to_string())?;
        let shape = shape
            .iter()
            .map(|&d| usize::try_from(d).unwrap_or(0))
            .collect();
        Ok((shape, values.to_vec()))
    }
}
