//! "Save as…": writes the open dataset (any layout, plantcentroids included) in stemmark's own
//! format into a new folder, with the annotations as they were in memory when the user asked.
//! Built on the dataset module's writers; images are copied byte for byte (only the layout
//! changes). It runs as a background job: it copies every image.

use std::path::Path;

use crate::annotate::Snapshot;
use crate::dataset::{save_annotation_file, save_dataset_meta, save_sequence_meta};

use super::jobs::JobProgress;

/// Writes `snapshot` into `target` (which must be missing or empty); returns the number of
/// frames. On an error the files already written stay, and the message names what failed.
pub fn save_as(
    snapshot: &Snapshot,
    target: &Path,
    progress: &JobProgress,
) -> Result<usize, String> {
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
    let dataset = &snapshot.dataset;
    let total = dataset.frame_count();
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
            let ann = snapshot
                .held_annotation(sequence, frame)
                .map_err(|e| format!("cannot save as: {e}"))?;
            let path = dir.join("annotations").join(format!("{}.json", frame.name));
            save_annotation_file(&path, &ann, Some(&dataset.meta), Some(ann.image))
                .map_err(|e| format!("cannot save as: {e}"))?;
            frames += 1;
            progress.set(frames, total);
        }
    }
    Ok(frames)
}
