//! "Save as…": writes the open dataset (any layout, plantcentroids included) in stemmark's own
//! format into a new folder, with the annotations as they are in memory. Built on the dataset
//! module's writers; images are copied byte for byte (only the layout changes).

use std::path::Path;

use crate::annotate::FrameKey;
use crate::dataset::{save_annotation_file, save_dataset_meta, save_sequence_meta};

use super::document::Document;

/// Writes `doc` into `target` (which must be missing or empty); returns the number of frames.
/// On an error the files already written stay, and the message names what failed.
pub fn save_as(doc: &Document, target: &Path) -> Result<usize, String> {
    if target.exists() {
        let empty = std::fs::read_dir(target)
            .map(|mut d| d.next().is_none())
            .unwrap_or(false);
        if !empty {
            return Err(format!(
                "cannot save as: the folder is not empty, pick a new one: {}",
                target.display()
            ));
        }
    }
    let dataset = &doc.dataset;
    save_dataset_meta(target, &dataset.meta).map_err(|e| format!("cannot save as: {e}"))?;
    let mut frames = 0;
    for sequence in &dataset.sequences {
        let dir = target.join("sequences").join(sequence.id());
        save_sequence_meta(&dir, &sequence.meta).map_err(|e| format!("cannot save as: {e}"))?;
        for sub in ["rgb", "nir", "annotations"] {
            let sub = dir.join(sub);
            std::fs::create_dir_all(&sub).map_err(|e| {
                format!(
                    "cannot save as: cannot create the folder: {e}: {}",
                    sub.display()
                )
            })?;
        }
        for frame in &sequence.frames {
            for (from, sub) in [(&frame.rgb, "rgb"), (&frame.nir, "nir")] {
                let to = dir.join(sub).join(format!("{}.png", frame.name));
                std::fs::copy(from, &to).map_err(|e| {
                    format!(
                        "cannot save as: cannot copy an image: {e}: {}",
                        from.display()
                    )
                })?;
            }
            let key = FrameKey::new(sequence.id(), &frame.name);
            let ann = match doc.annotations.get(&key) {
                Some(Ok(ann)) => ann.clone(),
                Some(Err(e)) => return Err(format!("cannot save as: frame {key}: {e}")),
                None => dataset
                    .load_annotation(sequence, frame)
                    .map_err(|e| format!("cannot save as: {e}"))?,
            };
            let path = dir.join("annotations").join(format!("{}.json", frame.name));
            save_annotation_file(&path, &ann, Some(&dataset.meta), Some(ann.image))
                .map_err(|e| format!("cannot save as: {e}"))?;
            frames += 1;
        }
    }
    Ok(frames)
}
