//! What a job on another thread reads: the dataset and its annotations as held at one moment.

use std::collections::HashMap;

use super::Document;
use crate::annotate::FrameKey;
use crate::dataset::{Dataset, Frame, FrameAnnotation, Sequence};

impl Document {
    /// A copy of the dataset and of every annotation as held, for work on another thread
    /// (Save as…, exports) that must write what the user sees.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            dataset: self.dataset.clone(),
            annotations: self.annotations.clone(),
        }
    }
}

/// The dataset and its annotations as they were held at one moment ([`Document::snapshot`]).
#[derive(Clone)]
pub struct Snapshot {
    pub dataset: Dataset,
    annotations: HashMap<FrameKey, Result<FrameAnnotation, String>>,
}

impl Snapshot {
    /// A frame's annotation as it was held, or why its file did not load.
    pub fn annotation(&self, key: &FrameKey) -> Option<Result<&FrameAnnotation, &str>> {
        self.annotations
            .get(key)
            .map(|a| a.as_ref().map_err(String::as_str))
    }

    /// A frame's annotation as it was held (read from its file when it was not), or why there is
    /// none.
    pub fn held_annotation(
        &self,
        seq: &Sequence,
        frame: &Frame,
    ) -> Result<FrameAnnotation, String> {
        held(&self.dataset, &self.annotations, seq, frame)
    }
}

/// A frame's annotation from `annotations`, else from its file.
fn held(
    dataset: &Dataset,
    annotations: &HashMap<FrameKey, Result<FrameAnnotation, String>>,
    seq: &Sequence,
    frame: &Frame,
) -> Result<FrameAnnotation, String> {
    match annotations.get(&FrameKey::new(seq.id(), &frame.name)) {
        Some(Ok(ann)) => Ok(ann.clone()),
        Some(Err(e)) => Err(format!(
            "the annotation of {}/{} did not load: {e}",
            seq.id(),
            frame.name
        )),
        None => dataset
            .load_annotation(seq, frame)
            .map_err(|e| e.to_string()),
    }
}
