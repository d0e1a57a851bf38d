//! The editing core against real files: autosave timing, conflicts, failures, the change state,
//! the dataset lock across processes, and undo/redo over random edit sequences.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use proptest::prelude::*;
use stemmark::annotate::{
    Autosave, AutosaveOptions, ChangeState, DatasetLock, Edit, FrameKey, History, LOCK_FILE_NAME,
    LockError, LockHolder, SaveEvent, changed_since_last_session, load_for_editing,
};
use stemmark::dataset::{Dataset, DatasetMeta, FrameAnnotation, FrameStatus, ImageSize};
use stemmark::geometry::Point;

mod support;

const WIDTH: u32 = 64;
const HEIGHT: u32 = 48;

/// A native dataset with one sequence `A-W4` of `frames` (RGB and NIR images, no annotations).
fn dataset(root: &Path, frames: &[&str]) -> Dataset {
    support::blank_dataset(root, "test", frames, WIDTH, HEIGHT)
}

fn annotation_path(root: &Path, frame: &str) -> PathBuf {
    root.join("sequences/A-W4/annotations")
        .join(format!("{frame}.json"))
}

fn add_point(ann: &mut FrameAnnotation, meta: &DatasetMeta, x: f64, y: f64) {
    let edit = Edit::AddPoint {
        class: "sugar_beet".into(),
        sep: Point::new(x, y),
    };
    stemmark::annotate::apply(ann, meta, &edit).unwrap();
}

/// Polls until `check` holds, for at most `limit`; how long it took.
fn wait_for(limit: Duration, mut check: impl FnMut() -> bool) -> Option<Duration> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if check() {
            return Some(start.elapsed());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

fn plants_on_disk(path: &Path) -> Option<usize> {
    let bytes = std::fs::read(path).ok()?;
    let ann: FrameAnnotation = serde_json::from_slice(&bytes).ok()?;
    Some(ann.plants.len())
}

/// Waits for the next event of the worker, for at most 2 s.
fn next_event(autosave: &Autosave) -> SaveEvent {
    let mut events = Vec::new();
    wait_for(Duration::from_secs(2), || {
        events.extend(autosave.poll());
        !events.is_empty()
    });
    events.into_iter().next().expect("an event within 2 s")
}

#[test]
fn an_edit_reaches_disk_within_a_second_and_a_burst_is_coalesced() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), &["0001", "0002"]);
    let autosave = Autosave::for_dataset(&ds, AutosaveOptions::default()).unwrap();
    let seq = &ds.sequences[0];
    let (mut ann, fingerprint) = load_for_editing(&ds, seq, &seq.frames[0]).unwrap();
    assert_eq!(fingerprint, None);
    let key = FrameKey::new("A-W4", "0001");
    autosave.loaded(&key, fingerprint);
    let path = annotation_path(dir.path(), "0001");

    add_point(&mut ann, &ds.meta, 10.0, 10.0);
    autosave.save(&key, &ann);
    let took = wait_for(Duration::from_secs(1), || plants_on_disk(&path) == Some(1));
    assert!(took.is_some(), "the edit was not on disk within 1 s");

    // A burst of 40 edits within ~200 ms: all on disk within 1 s of the last, in few writes.
    assert!(autosave.flush().all_saved());
    let _ = autosave.poll();
    for i in 0..40 {
        add_point(&mut ann, &ds.meta, 1.0 + f64::from(i), 20.0);
        autosave.save(&key, &ann);
        std::thread::sleep(Duration::from_millis(5));
    }
    let took = wait_for(Duration::from_secs(1), || plants_on_disk(&path) == Some(41));
    assert!(took.is_some(), "the burst was not on disk within 1 s");
    assert!(autosave.flush().all_saved());
    let saves = autosave
        .poll()
        .into_iter()
        .filter(|e| matches!(e, SaveEvent::Saved { .. }))
        .count();
    assert!(
        (1..=5).contains(&saves),
        "{saves} writes for one burst: not coalesced"
    );
    let reloaded = ds.load_annotation(seq, &seq.frames[0]).unwrap();
    assert_eq!(reloaded, ann);
    assert_eq!(reloaded.status, FrameStatus::InProgress);
    // Stemmark's own writes are not changes made by someone else.
    drop(autosave);
    assert!(changed_since_last_session(&ds).is_empty());
}

#[test]
fn flush_and_drop_write_what_is_pending() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), &["0001", "0002"]);
    let slow = AutosaveOptions {
        quiet: Duration::from_secs(30),
        ..AutosaveOptions::default()
    };
    let autosave = Autosave::for_dataset(&ds, slow.clone()).unwrap();
    let mut ann = FrameAnnotation::new(ImageSize {
        width: WIDTH,
        height: HEIGHT,
    });
    add_point(&mut ann, &ds.meta, 5.0, 5.0);
    let key = FrameKey::new("A-W4", "0001");
    autosave.loaded(&key, None);
    autosave.save(&key, &ann);
    assert!(autosave.flush().all_saved());
    assert_eq!(
        plants_on_disk(&annotation_path(dir.path(), "0001")),
        Some(1)
    );

    let key2 = FrameKey::new("A-W4", "0002");
    autosave.loaded(&key2, None);
    autosave.save(&key2, &ann);
    drop(autosave);
    assert_eq!(
        plants_on_disk(&annotation_path(dir.path(), "0002")),
        Some(1)
    );
}

#[test]
fn a_file_changed_on_disk_is_a_conflict_not_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), &["0001"]);
    let seq = &ds.sequences[0];
    let path = annotation_path(dir.path(), "0001");
    let key = FrameKey::new("A-W4", "0001");
    let autosave = Autosave::for_dataset(&ds, AutosaveOptions::default()).unwrap();

    let (mut ann, fingerprint) = load_for_editing(&ds, seq, &seq.frames[0]).unwrap();
    autosave.loaded(&key, fingerprint);
    add_point(&mut ann, &ds.meta, 1.0, 1.0);
    autosave.save(&key, &ann);
    assert!(autosave.flush().all_saved());
    let _ = autosave.poll();

    // Another program writes the file (three plants).
    let mut theirs = ann.clone();
    for i in 0..3 {
        add_point(&mut theirs, &ds.meta, 30.0, 10.0 + f64::from(i));
    }
    stemmark::dataset::io::write_json_atomic(&path, &theirs).unwrap();

    add_point(&mut ann, &ds.meta, 2.0, 2.0);
    autosave.save(&key, &ann);
    let event = next_event(&autosave);
    assert!(
        matches!(&event, SaveEvent::Conflict { key: k, path: p } if *k == key && *p == path),
        "{event:?}"
    );
    assert!(event.to_string().contains("0001.json"));
    assert_eq!(plants_on_disk(&path), Some(4), "their file was overwritten");
    let report = autosave.flush();
    assert_eq!(report.conflicts, vec![key.clone()]);
    // A flush (as before a quit) keeps the workbench's version beside the file, hidden from
    // the dataset: neither is lost, and the next opening says where.
    let [(kept_key, kept)] = report.kept.as_slice() else {
        panic!("{:?}", report.kept)
    };
    assert_eq!(kept_key, &key);
    assert!(
        kept.file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(".0001.kept-")
    );
    assert_eq!(plants_on_disk(kept), Some(2));
    assert_eq!(stemmark::annotate::kept_versions(&ds), vec![kept.clone()]);
    // More edits while in conflict stay in memory, and are kept in the same file.
    add_point(&mut ann, &ds.meta, 3.0, 3.0);
    autosave.save(&key, &ann);
    let report = autosave.flush();
    assert_eq!(report.conflicts, vec![key.clone()]);
    assert_eq!(report.kept, vec![(key.clone(), kept.clone())]);
    assert_eq!(plants_on_disk(kept), Some(3));
    assert_eq!(plants_on_disk(&path), Some(4));

    // "Overwrite": ours wins, and the copy kept beside goes.
    let kept = kept.clone();
    autosave.overwrite(&key);
    assert!(autosave.flush().all_saved());
    assert_eq!(plants_on_disk(&path), Some(3));
    assert!(!kept.exists());

    // "Reload": theirs wins, ours is dropped.
    stemmark::dataset::io::write_json_atomic(&path, &theirs).unwrap();
    add_point(&mut ann, &ds.meta, 4.0, 4.0);
    autosave.save(&key, &ann);
    assert_eq!(autosave.flush().conflicts, vec![key.clone()]);
    autosave.discard(&key);
    assert!(autosave.flush().all_saved());
    assert_eq!(plants_on_disk(&path), Some(4));
    let (reloaded, fingerprint) = load_for_editing(&ds, seq, &seq.frames[0]).unwrap();
    assert_eq!(reloaded, theirs);
    autosave.loaded(&key, fingerprint);
    let mut ann = reloaded;
    add_point(&mut ann, &ds.meta, 5.0, 5.0);
    autosave.save(&key, &ann);
    assert!(autosave.flush().all_saved());
    assert_eq!(plants_on_disk(&path), Some(5));
}

#[test]
fn a_failed_save_is_reported_kept_and_retried() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), &["0001"]);
    let path = annotation_path(dir.path(), "0001");
    // A folder where the file should be: the rename fails (even for root).
    std::fs::create_dir_all(path.join("blocker")).unwrap();
    let options = AutosaveOptions {
        retry_after: Duration::from_millis(100),
        ..AutosaveOptions::default()
    };
    let autosave = Autosave::for_dataset(&ds, options).unwrap();
    let key = FrameKey::new("A-W4", "0001");
    let mut ann = FrameAnnotation::new(ImageSize {
        width: WIDTH,
        height: HEIGHT,
    });
    add_point(&mut ann, &ds.meta, 5.0, 5.0);
    autosave.save(&key, &ann);
    let event = next_event(&autosave);
    let SaveEvent::Failed { path: p, .. } = &event else {
        panic!("expected a failure, got {event:?}");
    };
    assert_eq!(*p, path);
    assert!(event.to_string().ends_with("0001.json"), "{event}");
    assert_eq!(autosave.flush().failed, vec![key.clone()]);

    std::fs::remove_dir_all(&path).unwrap();
    let saved = wait_for(Duration::from_secs(2), || plants_on_disk(&path) == Some(1));
    assert!(saved.is_some(), "the write was not retried");
    assert!(autosave.flush().all_saved());
}

#[test]
fn an_invalid_annotation_is_never_written() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), &["0001"]);
    let autosave = Autosave::for_dataset(&ds, AutosaveOptions::default()).unwrap();
    let key = FrameKey::new("A-W4", "0001");
    let mut ann = FrameAnnotation::new(ImageSize {
        width: WIDTH,
        height: HEIGHT,
    });
    ann.plants.push(stemmark::dataset::Plant::point(
        1,
        "no_such_class",
        Point::new(1.0, 1.0),
    ));
    autosave.save(&key, &ann);
    let event = next_event(&autosave);
    assert!(matches!(event, SaveEvent::Failed { .. }), "{event:?}");
    assert!(!annotation_path(dir.path(), "0001").exists());
}

#[test]
fn changes_made_by_other_programs_are_reported_next_session() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), &["0001", "0002", "0003"]);
    assert!(changed_since_last_session(&ds).is_empty(), "never opened");
    let key = FrameKey::new("A-W4", "0001");
    let mut ann = FrameAnnotation::new(ImageSize {
        width: WIDTH,
        height: HEIGHT,
    });
    add_point(&mut ann, &ds.meta, 5.0, 5.0);
    {
        let autosave = Autosave::for_dataset(&ds, AutosaveOptions::default()).unwrap();
        for frame in ["0001", "0002"] {
            let key = FrameKey::new("A-W4", frame);
            autosave.loaded(&key, None);
            autosave.save(&key, &ann);
        }
        assert!(autosave.flush().all_saved());
    }
    assert!(ChangeState::path(dir.path()).exists());
    assert!(changed_since_last_session(&ds).is_empty());

    // Between sessions: 0001 edited, 0002 removed, 0003 added by hand.
    add_point(&mut ann, &ds.meta, 6.0, 6.0);
    stemmark::dataset::io::write_json_atomic(&annotation_path(dir.path(), "0001"), &ann).unwrap();
    std::fs::remove_file(annotation_path(dir.path(), "0002")).unwrap();
    stemmark::dataset::io::write_json_atomic(&annotation_path(dir.path(), "0003"), &ann).unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    let changed = changed_since_last_session(&ds);
    let expected: Vec<PathBuf> = ["0001", "0002", "0003"]
        .iter()
        .map(|f| annotation_path(dir.path(), f))
        .collect();
    assert_eq!(changed, expected);
    // The dataset still validates: the state folder and lock are not taken for data.
    let _lock = DatasetLock::acquire(dir.path()).unwrap();
    let report = stemmark::dataset::validate_dataset(dir.path());
    assert!(report.is_ok(), "{report:?}");

    // Opening it for writing takes a new baseline: nothing to report next time.
    let autosave = Autosave::for_dataset(&ds, AutosaveOptions::default()).unwrap();
    autosave.save(&key, &ann);
    drop(autosave);
    assert!(changed_since_last_session(&ds).is_empty());
}

#[test]
fn a_second_instance_is_refused_and_told_who_holds_the_lock() {
    let dir = tempfile::tempdir().unwrap();
    let first = DatasetLock::acquire(dir.path()).unwrap();
    let err = DatasetLock::acquire(dir.path()).unwrap_err();
    let LockError::Held { holder, path } = &err else {
        panic!("{err}");
    };
    assert_eq!(holder.pid, std::process::id());
    assert_eq!(*path, dir.path().join(LOCK_FILE_NAME));
    let message = err.to_string();
    assert!(message.contains("read-only") && message.contains(&holder.host));
    drop(first);
    assert!(!dir.path().join(LOCK_FILE_NAME).exists());
}

#[cfg(target_os = "linux")]
#[test]
fn the_lock_of_a_process_that_died_is_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    // A real process that has exited: its pid is not alive any more.
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    let dead = LockHolder {
        pid,
        process_start_ticks: None,
        ..LockHolder::this_process()
    };
    let path = dir.path().join(LOCK_FILE_NAME);
    std::fs::write(&path, serde_json::to_vec(&dead).unwrap()).unwrap();
    let lock = DatasetLock::acquire(dir.path()).unwrap();
    assert_eq!(lock.holder().pid, std::process::id());
    assert_eq!(
        DatasetLock::holder_of(dir.path()).unwrap().pid,
        std::process::id()
    );
}

// ---------------------------------------------------------------------------------------------
// Copying from the previous frame, on the synthetic generator's frames.

/// The true image shift from frame `k` to `k + 1`: the world point at the centre of frame k,
/// seen from frame k + 1's true pose (`synthetic`'s nadir camera, 0.3 mm per pixel).
fn true_shift(prev: &stemmark::synthetic::Pose, next: &stemmark::synthetic::Pose) -> (f64, f64) {
    let mm_per_px = stemmark::synthetic::GSD_MM_PER_PX;
    let dx = (prev.x_m - next.x_m) * 1e3 / mm_per_px;
    let dy = (prev.y_m - next.y_m) * 1e3 / mm_per_px;
    let (sin, cos) = next.yaw_rad.sin_cos();
    (cos * dx + sin * dy, -sin * dx + cos * dy)
}

#[test]
fn the_shift_between_synthetic_frames_is_found_and_copied_seps_land_on_their_plants() {
    use stemmark::annotate::{is_proposal, proposals_from_previous};
    use stemmark::registration::estimate_shift;
    use stemmark::synthetic::{SynthConfig, render_frame};

    let config = SynthConfig {
        sequences: vec!["A-W4".into(), "D-W8".into()],
        frames: 3,
        fields: Default::default(),
        ..SynthConfig::default()
    };
    let mut checked = 0;
    for (sequence, k) in [("A-W4", 0), ("A-W4", 1), ("D-W8", 1)] {
        let prev = render_frame(&config, sequence, k).unwrap();
        let next = render_frame(&config, sequence, k + 1).unwrap();
        let nir = |f: &stemmark::synthetic::RenderedFrame| -> Vec<f32> {
            f.nir.iter().map(|&v| f32::from(v)).collect()
        };
        let (w, h) = (prev.width as usize, prev.height as usize);
        let shift = estimate_shift(&nir(&prev), &nir(&next), w, h);
        let (tx, ty) = true_shift(&prev.pose_true, &next.pose_true);
        assert!(
            (shift.dx_px - tx).abs() < 3.0 && (shift.dy_px - ty).abs() < 3.0,
            "{sequence} {k}: estimated {shift:?}, true ({tx:.1}, {ty:.1})"
        );
        assert!(shift.is_confident(), "{sequence} {k}: {shift:?}");

        let size = next.annotation.image;
        let proposals = proposals_from_previous(&prev.annotation, shift, size);
        assert!(proposals.iter().all(is_proposal));
        let inner = |p: Point| {
            p.x > 40.0
                && p.y > 40.0
                && p.x < f64::from(size.width) - 40.0
                && p.y < f64::from(size.height) - 40.0
        };
        for proposal in proposals.iter().filter(|p| p.polygon.is_none()) {
            let sep = proposal.sep_point();
            if !inner(sep) {
                continue;
            }
            let nearest = next
                .annotation
                .plants
                .iter()
                .map(|q| q.sep_point().distance(sep))
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 4.0,
                "{sequence} {k}: a copied SEP is {nearest:.1} px from the nearest plant"
            );
            checked += 1;
        }
        // Those that left the view are dropped.
        assert!(proposals.len() < prev.annotation.plants.len());
    }
    assert!(checked >= 5, "only {checked} copied SEPs in view to check");
}

// ---------------------------------------------------------------------------------------------
// Undo and redo over random edit sequences.

/// An edit chosen by index into the current annotation, so that most generated edits apply.
#[derive(Clone, Debug)]
enum Op {
    AddPoint(f64, f64),
    AddSquare(f64, f64, f64),
    Move(usize, f64, f64),
    MoveVertex(usize, usize, f64, f64),
    InsertVertex(usize, usize, f64, f64),
    DeleteVertex(usize, usize),
    Delete(usize),
    Uncertain(usize, bool),
    Note(usize, Option<String>),
    Class(usize, bool),
    Status(u8),
    /// A drag: several moves of one plant as one interaction.
    Drag(usize, Vec<(f64, f64)>),
    Undo,
    Redo,
}

fn coord() -> impl Strategy<Value = f64> {
    // Some coordinates fall outside the 64×48 image, so refusals are exercised too.
    -4.0..70.0f64
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (coord(), coord()).prop_map(|(x, y)| Op::AddPoint(x, y)),
        (coord(), coord(), 0.5..20.0f64).prop_map(|(x, y, s)| Op::AddSquare(x, y, s)),
        (any::<usize>(), coord(), coord()).prop_map(|(i, x, y)| Op::Move(i, x, y)),
        (any::<usize>(), 0..6usize, coord(), coord())
            .prop_map(|(i, v, x, y)| Op::MoveVertex(i, v, x, y)),
        (any::<usize>(), 0..6usize, coord(), coord())
            .prop_map(|(i, v, x, y)| Op::InsertVertex(i, v, x, y)),
        (any::<usize>(), 0..6usize).prop_map(|(i, v)| Op::DeleteVertex(i, v)),
        any::<usize>().prop_map(Op::Delete),
        (any::<usize>(), any::<bool>()).prop_map(|(i, u)| Op::Uncertain(i, u)),
        (any::<usize>(), proptest::option::of("[a-z ]{0,8}")).prop_map(|(i, n)| Op::Note(i, n)),
        (any::<usize>(), any::<bool>()).prop_map(|(i, d)| Op::Class(i, d)),
        (0..4u8).prop_map(Op::Status),
        (
            any::<usize>(),
            proptest::collection::vec((coord(), coord()), 1..6)
        )
            .prop_map(|(i, moves)| Op::Drag(i, moves)),
        Just(Op::Undo),
        Just(Op::Redo),
    ]
}

fn plant_id(ann: &FrameAnnotation, i: usize) -> u64 {
    if ann.plants.is_empty() {
        // No plant: an id that does not exist, so the edit is refused.
        999
    } else {
        ann.plants[i % ann.plants.len()].id
    }
}

fn edit_of(ann: &FrameAnnotation, op: &Op) -> Option<Edit> {
    let p = |x, y| Point::new(x, y);
    Some(match op {
        Op::AddPoint(x, y) => Edit::AddPoint {
            class: "sugar_beet".into(),
            sep: p(*x, *y),
        },
        Op::AddSquare(x, y, s) => Edit::AddPolygon {
            class: "grass_weed".into(),
            vertices: vec![p(*x, *y), p(x + s, *y), p(x + s, y + s), p(*x, y + s)],
        },
        Op::Move(i, x, y) => Edit::MovePlant {
            plant_id: plant_id(ann, *i),
            to: p(*x, *y),
        },
        Op::MoveVertex(i, v, x, y) => Edit::MoveVertex {
            plant_id: plant_id(ann, *i),
            index: *v,
            to: p(*x, *y),
        },
        Op::InsertVertex(i, v, x, y) => Edit::InsertVertex {
            plant_id: plant_id(ann, *i),
            index: *v,
            at: p(*x, *y),
        },
        Op::DeleteVertex(i, v) => Edit::DeleteVertex {
            plant_id: plant_id(ann, *i),
            index: *v,
        },
        Op::Delete(i) => Edit::DeletePlants {
            plant_ids: vec![plant_id(ann, *i)],
        },
        Op::Uncertain(i, u) => Edit::SetUncertain {
            plant_ids: vec![plant_id(ann, *i)],
            uncertain: *u,
        },
        Op::Note(i, n) => Edit::SetNote {
            plant_id: plant_id(ann, *i),
            note: n.clone(),
        },
        Op::Class(i, dicot) => Edit::SetClass {
            plant_ids: vec![plant_id(ann, *i)],
            class: if *dicot { "dicot_weed" } else { "sugar_beet" }.into(),
        },
        Op::Status(s) => Edit::SetStatus(match s {
            0 => FrameStatus::Unlabelled,
            1 => FrameStatus::InProgress,
            2 => FrameStatus::Done,
            _ => FrameStatus::Reviewed,
        }),
        Op::Drag(..) | Op::Undo | Op::Redo => return None,
    })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Every state the user saw is reached again by undoing, in reverse order, and redoing all
    /// gives the final state; refused edits change nothing.
    #[test]
    fn undo_all_gives_the_original_and_redo_all_the_final(ops in proptest::collection::vec(op(), 1..40)) {
        let meta = DatasetMeta::new("test");
        let mut ann = FrameAnnotation::new(ImageSize { width: WIDTH, height: HEIGHT });
        let mut history = History::new(1000);
        // The distinct states on the undo path: what undo must walk back through.
        let mut timeline = vec![ann.clone()];
        let mut cursor = 0usize;
        for op in &ops {
            match op {
                Op::Undo => {
                    if history.undo_in_place(&mut ann) {
                        cursor -= 1;
                    }
                    prop_assert_eq!(&ann, &timeline[cursor]);
                }
                Op::Redo => {
                    if history.redo_in_place(&mut ann) {
                        cursor += 1;
                    }
                    prop_assert_eq!(&ann, &timeline[cursor]);
                }
                Op::Drag(i, moves) => {
                    let before = ann.clone();
                    history.begin_interaction(&ann);
                    for &(x, y) in moves {
                        let edit = Edit::MovePlant { plant_id: plant_id(&ann, *i), to: Point::new(x, y) };
                        let _ = history.apply(&mut ann, &meta, &edit);
                    }
                    history.end_interaction(&ann);
                    if ann != before {
                        timeline.truncate(cursor + 1);
                        timeline.push(ann.clone());
                        cursor += 1;
                    }
                }
                op => {
                    let Some(edit) = edit_of(&ann, op) else { continue };
                    let before = ann.clone();
                    match history.apply(&mut ann, &meta, &edit) {
                        Ok(applied) => {
                            prop_assert_eq!(applied.changed, ann != before);
                            if applied.changed {
                                timeline.truncate(cursor + 1);
                                timeline.push(ann.clone());
                                cursor += 1;
                            }
                        }
                        Err(_) => prop_assert_eq!(&ann, &before),
                    }
                }
            }
        }
        let last = timeline.len() - 1;
        while history.undo_in_place(&mut ann) {}
        prop_assert_eq!(&ann, &timeline[0]);
        while history.redo_in_place(&mut ann) {}
        prop_assert_eq!(&ann, &timeline[last]);
    }
}

/// A save that still fails when the workbench closes (here a folder stands where the file goes;
/// a full disk fails the same way): the edit is kept outside the dataset, in the recovery
/// folder, and the next opening says where.
#[test]
fn an_edit_that_cannot_be_saved_at_quit_is_kept_outside_and_listed_next_time() {
    use stemmark::annotate::Document;
    use stemmark::annotate::recovery::{dataset_folder, kept_edits};
    let dir = tempfile::tempdir().unwrap();
    let ds = dataset(dir.path(), &["0001"]);
    let path = annotation_path(dir.path(), "0001");
    std::fs::create_dir_all(path.join("blocker")).unwrap();
    let user_data = tempfile::tempdir().unwrap();
    let recovery = user_data.path().join("recovery");
    let folder = dataset_folder(&recovery, &ds.root);
    let options = AutosaveOptions {
        retry_after: Duration::from_secs(60),
        recovery: Some(folder.clone()),
        ..AutosaveOptions::default()
    };
    let autosave = Autosave::for_dataset(&ds, options).unwrap();
    let key = FrameKey::new("A-W4", "0001");
    let mut ann = FrameAnnotation::new(ImageSize {
        width: WIDTH,
        height: HEIGHT,
    });
    add_point(&mut ann, &ds.meta, 5.0, 5.0);
    add_point(&mut ann, &ds.meta, 9.0, 7.0);
    autosave.save(&key, &ann);
    let event = next_event(&autosave);
    assert!(matches!(event, SaveEvent::Failed { .. }), "{event:?}");
    let report = autosave.flush();
    assert_eq!(report.failed, std::slice::from_ref(&key));
    let kept = folder.join("A-W4/0001.json");
    assert_eq!(report.recovered, [(key.clone(), kept.clone())]);
    drop(autosave);
    assert!(!kept.starts_with(&ds.root), "outside the dataset");
    let back: FrameAnnotation = serde_json::from_slice(&std::fs::read(&kept).unwrap()).unwrap();
    assert_eq!(back.plants.len(), 2, "the unsaved edit, whole");

    std::fs::remove_dir_all(&path).unwrap();
    let doc = Document::open_with_recovery(&ds.root, &Default::default(), Some(recovery)).unwrap();
    let notice = doc
        .notices()
        .iter()
        .find(|n| n.contains("could not save when it last closed"))
        .unwrap_or_else(|| panic!("no notice in {:?}", doc.notices()));
    assert!(notice.contains(&kept.display().to_string()), "{notice}");
    assert_eq!(kept_edits(&folder), [kept]);
}

/// The folder of a small tmpfs mounted for this test, when it runs inside its own mount
/// namespace ([`on_a_small_disk`]).
const SMALL_DISK: &str = "STEMMARK_TEST_SMALL_DISK";

/// Runs the test `name` again inside a private mount namespace (`unshare`) with a 512 KiB
/// tmpfs mounted on a fresh folder, named in [`SMALL_DISK`], and returns true once that run
/// passed; returns false when this is that run. Without `unshare` (or the right to mount in a
/// namespace of its own) the test cannot run: under CI that fails, elsewhere it says so.
fn on_a_small_disk(name: &str) -> bool {
    if std::env::var_os(SMALL_DISK).is_some() {
        return false;
    }
    let disk = tempfile::tempdir().unwrap();
    let exe = std::env::current_exe().unwrap();
    let script = "mount -t tmpfs -o size=512k stemmark-small \"$0\" && exec \"$1\" --exact \"$2\" \
                  --nocapture --test-threads 1";
    let out = std::process::Command::new("unshare")
        .args(["--map-root-user", "--mount", "sh", "-c", script])
        .arg(disk.path())
        .arg(&exe)
        .arg(name)
        .env(SMALL_DISK, disk.path())
        .output();
    let text = |o: &std::process::Output| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    };
    let ran = out
        .as_ref()
        .is_ok_and(|o| text(o).contains(&format!("test {name} ... ")));
    if !ran {
        let why = match &out {
            Ok(o) => text(o),
            Err(e) => e.to_string(),
        };
        assert!(
            std::env::var_os("CI").is_none(),
            "no small disk for {name} (unshare and a tmpfs mount are needed): {why}"
        );
        eprintln!("skipped {name}: no small disk (unshare and a tmpfs mount): {why}");
        return true;
    }
    let out = out.unwrap();
    assert!(out.status.success(), "{}", text(&out));
    true
}

/// Fills the file system holding `dir` until a write fails, as a full disk does.
fn fill_disk(dir: &Path) -> PathBuf {
    use std::io::Write;
    let filler = dir.join("filler");
    let mut file = std::fs::File::create(&filler).unwrap();
    let block = vec![0u8; 4096];
    loop {
        if let Err(e) = file.write_all(&block).and_then(|()| file.sync_all()) {
            assert_eq!(e.kind(), std::io::ErrorKind::StorageFull, "{e}");
            return filler;
        }
    }
}

/// A save that hits a real full disk (ENOSPC from a small tmpfs, not a made-up error): the
/// status says "disk full", the file on disk keeps its old content and no temporary file stays
/// beside it; once space is freed the retry writes the edit; and a flush while the disk is full
/// keeps the edit outside the dataset.
#[test]
fn a_save_on_a_really_full_disk_keeps_the_file_and_the_edit() {
    use stemmark::annotate::SaveProblem;
    use stemmark::annotate::recovery::dataset_folder;
    if on_a_small_disk("a_save_on_a_really_full_disk_keeps_the_file_and_the_edit") {
        return;
    }
    let disk = PathBuf::from(std::env::var_os(SMALL_DISK).unwrap());
    let ds = dataset(&disk, &["0001"]);
    let path = annotation_path(&disk, "0001");
    let mut ann = FrameAnnotation::new(ImageSize {
        width: WIDTH,
        height: HEIGHT,
    });
    add_point(&mut ann, &ds.meta, 5.0, 5.0);
    stemmark::dataset::save_annotation_file(&path, &ann, Some(&ds.meta), None).unwrap();
    let before = std::fs::read(&path).unwrap();
    let outside = tempfile::tempdir().unwrap();
    let recovery = dataset_folder(&outside.path().join("recovery"), &ds.root);
    let options = AutosaveOptions {
        quiet: Duration::from_millis(10),
        retry_after: Duration::from_millis(100),
        recovery: Some(recovery.clone()),
    };
    let autosave = Autosave::for_dataset(&ds, options).unwrap();
    let key = FrameKey::new("A-W4", "0001");
    let filler = fill_disk(&disk);

    add_point(&mut ann, &ds.meta, 9.0, 7.0);
    autosave.save(&key, &ann);
    match next_event(&autosave) {
        SaveEvent::Failed {
            problem, message, ..
        } => {
            assert_eq!(problem, SaveProblem::DiskFull, "{message}");
            assert_eq!(problem.to_string(), "disk full");
        }
        other => panic!("expected a failed save, got {other:?}"),
    }
    assert_eq!(std::fs::read(&path).unwrap(), before, "the old file, whole");
    let folder = path.parent().unwrap();
    let names: Vec<String> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["0001.json"], "no temporary file left beside it");

    // Space again: the retry writes the edit.
    std::fs::remove_file(&filler).unwrap();
    let saved = wait_for(Duration::from_secs(5), || {
        autosave
            .poll()
            .iter()
            .any(|e| matches!(e, SaveEvent::Saved { .. }))
    });
    assert!(saved.is_some(), "the retry saves once there is space");
    assert_eq!(plants_on_disk(&path), Some(2));

    // Full again, and the workbench closes: the edit goes outside the dataset.
    let _filler = fill_disk(&disk);
    add_point(&mut ann, &ds.meta, 20.0, 20.0);
    autosave.save(&key, &ann);
    let report = autosave.flush();
    assert_eq!(report.failed, std::slice::from_ref(&key));
    let kept = recovery.join("A-W4/0001.json");
    assert_eq!(report.recovered, [(key, kept.clone())]);
    assert_eq!(plants_on_disk(&kept), Some(3));
    assert_eq!(
        plants_on_disk(&path),
        Some(2),
        "the file keeps the last save"
    );
}
