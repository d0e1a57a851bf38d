//! The editing service driven alone, on generated datasets.

use super::*;
use crate::dataset::Plant;
use crate::geometry::Point;
use crate::synthetic::{SynthConfig, generate_dataset};

/// A small generated dataset of one sequence of two frames.
fn dataset(dir: &Path) -> PathBuf {
    let root = dir.join("data");
    let config = SynthConfig {
        seed: 5,
        frames: 2,
        sequences: vec!["A-W4".into()],
        width: 320,
        height: 240,
        fields: Default::default(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &root, &|_, _| {}).unwrap();
    root
}

fn open(root: &Path) -> Document {
    Document::open(root, &AtomicUsize::new(0)).unwrap()
}

/// The dataset of [`dataset`] in `dir`, opened, and its first frame.
fn first_frame(dir: &Path) -> (PathBuf, Document, FrameKey) {
    let root = dataset(dir);
    let doc = open(&root);
    let key = doc.key(0, 0).unwrap();
    (root, doc, key)
}

fn add_point(doc: &mut Document, key: &FrameKey, x: f64) -> Result<Applied, DocumentError> {
    doc.apply(
        key,
        &Edit::AddPoint {
            class: "sugar_beet".into(),
            sep: Point::new(x, 10.0),
        },
    )
}

fn wait_saved(doc: &mut Document) {
    for _ in 0..400 {
        doc.poll_saves();
        if doc.all_saved() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    panic!("edits not saved: {:?}", doc.unsaved());
}

#[test]
fn temporary_files_a_kill_left_are_removed_at_the_next_open() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path());
    let annotations = root.join("sequences/A-W4/annotations");
    let left = annotations.join(".stemmark-AbC123.tmp");
    std::fs::write(&left, b"{\"schema_version\": 1, \"ima").unwrap();
    let kept = annotations.join("notes.tmp");
    std::fs::write(&kept, b"someone else's").unwrap();
    let doc = open(&root);
    assert!(!left.exists());
    assert!(kept.exists(), "only stemmark's own temporary files go");
    drop(doc);
    // A read-only opening (another instance holds the lock) removes nothing.
    let _holder = DatasetLock::acquire(&root).unwrap();
    std::fs::write(&left, b"half").unwrap();
    let doc = open(&root);
    assert!(doc.read_only.is_some());
    assert!(left.exists());
}

#[cfg(target_os = "linux")]
#[test]
fn a_stale_lock_taken_over_is_a_notice_for_the_user() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path());
    let gone = super::super::LockHolder {
        // Above the kernel's pid limit: a process that cannot be running.
        pid: 4_194_304 + 17,
        ..super::super::LockHolder::this_process()
    };
    std::fs::write(
        root.join(super::super::LOCK_FILE_NAME),
        serde_json::to_vec(&gone).unwrap(),
    )
    .unwrap();
    let doc = open(&root);
    assert!(doc.read_only.is_none());
    assert!(
        doc.notices()
            .iter()
            .any(|n| n.starts_with("Took over the dataset's lock from process 4194321")),
        "{:?}",
        doc.notices()
    );
}

fn plants(doc: &Document, key: &FrameKey) -> Vec<Plant> {
    doc.loaded_annotation(key).unwrap().plants.clone()
}

#[test]
fn an_edit_is_one_undo_step_and_reaches_the_disk() {
    let dir = tempfile::tempdir().unwrap();
    let (root, mut doc, key) = first_frame(dir.path());
    let before = plants(&doc, &key).len();
    let applied = add_point(&mut doc, &key, 20.0).unwrap();
    assert!(applied.changed);
    assert!(doc.unsaved().contains(&key));
    assert_eq!(doc.undo_redo_steps(&key), (1, 0));
    wait_saved(&mut doc);
    let reopened = Dataset::open(&root).unwrap();
    let seq = &reopened.sequences[0];
    let on_disk = reopened.load_annotation(seq, &seq.frames[0]).unwrap();
    assert_eq!(on_disk.plants.len(), before + 1);

    assert!(doc.undo(&key).unwrap());
    assert_eq!(plants(&doc, &key).len(), before);
    assert!(doc.redo(&key).unwrap());
    assert_eq!(plants(&doc, &key).len(), before + 1);
    assert!(!doc.redo(&key).unwrap(), "nothing left to redo");
    wait_saved(&mut doc);
}

#[test]
fn a_refused_edit_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (_, mut doc, key) = first_frame(dir.path());
    let before = plants(&doc, &key);
    let err = add_point(&mut doc, &key, -5.0).unwrap_err();
    assert!(matches!(err, DocumentError::Refused(_)), "{err}");
    assert_eq!(plants(&doc, &key), before);
    assert!(doc.all_saved());
    assert_eq!(doc.undo_redo_steps(&key), (0, 0));
    let unknown = FrameKey::new("A-W4", "no-such-frame");
    assert!(matches!(
        add_point(&mut doc, &unknown, 5.0),
        Err(DocumentError::UnknownFrame(_))
    ));
}

#[test]
fn an_interaction_is_one_undo_step() {
    let dir = tempfile::tempdir().unwrap();
    let (_, mut doc, key) = first_frame(dir.path());
    let id = add_point(&mut doc, &key, 20.0)
        .unwrap()
        .new_plant_id()
        .unwrap();
    doc.begin_interaction(&key);
    for note in ["a", "ab", "abc"] {
        doc.apply(
            &key,
            &Edit::SetNote {
                plant_id: id,
                note: Some(note.into()),
            },
        )
        .unwrap();
    }
    doc.end_interaction(&key);
    assert_eq!(doc.undo_redo_steps(&key), (2, 0));
    assert!(doc.undo(&key).unwrap());
    let plant = plants(&doc, &key).into_iter().find(|p| p.id == id).unwrap();
    assert_eq!(plant.note, None, "one undo takes the whole note back");
}

#[test]
fn replace_is_one_step_and_skips_an_equal_annotation() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path());
    let mut doc = open(&root);
    let key = doc.key(0, 1).unwrap();
    let held = doc.loaded_annotation(&key).unwrap().clone();
    assert!(!doc.replace(&key, held.clone()).unwrap());
    let empty = FrameAnnotation::new(held.image);
    assert!(doc.replace(&key, empty).unwrap());
    assert!(plants(&doc, &key).is_empty());
    assert!(doc.undo(&key).unwrap());
    assert_eq!(plants(&doc, &key), held.plants);
    wait_saved(&mut doc);
}

#[test]
fn a_second_document_is_read_only_and_refuses_every_change() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path());
    let _first = open(&root);
    let mut second = open(&root);
    let reason = second.read_only.clone().unwrap();
    assert!(reason.contains("another stemmark"), "{reason}");
    let key = second.key(0, 0).unwrap();
    let held = second.loaded_annotation(&key).unwrap().clone();
    for result in [
        add_point(&mut second, &key, 20.0).map(|_| ()),
        second.undo(&key).map(|_| ()),
        second
            .replace(&key, FrameAnnotation::new(held.image))
            .map(|_| ()),
    ] {
        assert!(matches!(result, Err(DocumentError::ReadOnly { .. })));
    }
    assert_eq!(second.loaded_annotation(&key), Some(&held));
    assert!(second.flush().is_none(), "no autosave when read-only");
}

#[test]
fn a_frame_whose_file_did_not_load_is_not_edited() {
    let dir = tempfile::tempdir().unwrap();
    let root = dataset(dir.path());
    let path = {
        let doc = open(&root);
        doc.annotation_path(&doc.key(0, 0).unwrap()).unwrap()
    };
    std::fs::write(&path, b"{ truncated").unwrap();
    let mut doc = open(&root);
    let key = doc.key(0, 0).unwrap();
    assert!(doc.annotation(&key).unwrap().is_err());
    let err = add_point(&mut doc, &key, 20.0).unwrap_err();
    assert!(matches!(err, DocumentError::NotLoaded { .. }), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), b"{ truncated");
}

#[test]
fn a_reload_read_on_another_thread_takes_the_files_version_and_its_history_goes() {
    let dir = tempfile::tempdir().unwrap();
    let (_, mut doc, key) = first_frame(dir.path());
    add_point(&mut doc, &key, 20.0).unwrap();
    wait_saved(&mut doc);
    // Another program empties the file.
    let path = doc.annotation_path(&key).unwrap();
    let mut theirs = doc.loaded_annotation(&key).unwrap().clone();
    theirs.plants.clear();
    crate::dataset::save_annotation_file(&path, &theirs, Some(&doc.dataset.meta), None).unwrap();
    doc.check_on_disk(&key);
    for _ in 0..400 {
        doc.poll_saves();
        if doc.conflicts().contains(&key) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert_eq!(doc.conflicts(), std::slice::from_ref(&key));

    let dataset = doc.dataset.clone();
    let thread_key = key.clone();
    let disk = std::thread::spawn(move || DiskVersion::read(&dataset, &thread_key))
        .join()
        .unwrap();
    assert!(disk.is_some());
    let revision = doc.revision();
    doc.resolve_conflict_with(&key, Resolution::Reload, disk);
    assert!(doc.conflicts().is_empty());
    assert!(plants(&doc, &key).is_empty());
    assert_eq!(doc.undo_redo_steps(&key), (0, 0));
    assert!(doc.revision() > revision);
    assert!(doc.all_saved());
}
