//! SIGKILL during a burst of edits never leaves a truncated or invalid annotation file, and loses
//! at most about the last second of edits.
//!
//! The test binary runs itself as the child (the `burst_child` test, which does nothing unless
//! `STEMMARK_BURST_CHILD` names a dataset): the child takes the dataset's lock, starts the real
//! autosave worker and edits three frames as fast as it can, printing each edit's number; the
//! parent kills it with SIGKILL at random moments, 30 times, and after each kill checks every
//! annotation file, the dataset's validation, and that the edits handed over more than a second
//! before the kill are on disk.

#![allow(clippy::unwrap_used, clippy::expect_used)] // Tests may unwrap.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use stemmark::annotate::{
    Autosave, AutosaveOptions, DatasetLock, Edit, FrameKey, apply, changed_since_last_session,
    load_for_editing,
};
use stemmark::dataset::{Dataset, FrameAnnotation, validate_dataset};
use stemmark::geometry::Point;

mod support;

const CHILD_ENV: &str = "STEMMARK_BURST_CHILD";
const SEED_ENV: &str = "STEMMARK_BURST_SEED";
const QUIET_ENV: &str = "STEMMARK_BURST_QUIET_MS";
const FRAMES: [&str; 3] = ["0001", "0002", "0003"];
const WIDTH: u32 = 640;
const HEIGHT: u32 = 480;
/// Key of the annotation's `extra` where the child counts its edits of that frame.
const COUNTER: &str = "burst_edit";
const KILLS: usize = 30;
/// The promise is 1 s; the margin absorbs a loaded 2-core CI machine.
const DURABLE_AFTER: Duration = Duration::from_millis(1500);

fn dataset(root: &Path) {
    support::blank_dataset(root, "kill test", &FRAMES, WIDTH, HEIGHT);
}

fn counter(ann: &FrameAnnotation) -> u64 {
    ann.extra
        .get(COUNTER)
        .and_then(serde_json::Value::as_u64)
        .unwrap_or(0)
}

/// The child: edits until killed (or for 20 s at most).
#[test]
fn burst_child() {
    let Ok(root) = std::env::var(CHILD_ENV) else {
        return;
    };
    let seed: u64 = std::env::var(SEED_ENV).unwrap().parse().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let ds = Dataset::open(Path::new(&root)).unwrap();
    let _lock = DatasetLock::acquire(&ds.root).unwrap();
    let options = AutosaveOptions {
        quiet: Duration::from_millis(std::env::var(QUIET_ENV).unwrap().parse().unwrap()),
        ..AutosaveOptions::default()
    };
    let autosave = Autosave::for_dataset(&ds, options).unwrap();
    let seq = &ds.sequences[0];
    let mut frames: Vec<(FrameKey, FrameAnnotation)> = seq
        .frames
        .iter()
        .map(|frame| {
            let (ann, fingerprint) = load_for_editing(&ds, seq, frame).unwrap();
            let key = FrameKey::new(seq.id(), &frame.name);
            autosave.loaded(&key, fingerprint);
            (key, ann)
        })
        .collect();
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready").unwrap();
    out.flush().unwrap();
    let start = Instant::now();
    let mut i = 0usize;
    while start.elapsed() < Duration::from_secs(20) {
        let (key, ann) = &mut frames[i % FRAMES.len()];
        i += 1;
        let x = rng.random_range(10.0..f64::from(WIDTH) - 30.0);
        let y = rng.random_range(10.0..f64::from(HEIGHT) - 30.0);
        let edit = if ann.plants.len() > 300 {
            let plant_ids = ann.plants.iter().take(60).map(|p| p.id).collect();
            Edit::DeletePlants { plant_ids }
        } else if i.is_multiple_of(7) {
            let s = rng.random_range(3.0..20.0);
            let p = Point::new;
            Edit::AddPolygon {
                class: "grass_weed".into(),
                vertices: vec![p(x, y), p(x + s, y), p(x + s, y + s), p(x, y + s)],
            }
        } else if i.is_multiple_of(5) && !ann.plants.is_empty() {
            let plant = &ann.plants[rng.random_range(0..ann.plants.len())];
            Edit::MovePlant {
                plant_id: plant.id,
                to: Point::new(x, y),
            }
        } else {
            Edit::AddPoint {
                class: "sugar_beet".into(),
                sep: Point::new(x, y),
            }
        };
        // A move that would push a polygon out of the image is refused: fine, skip it.
        if apply(ann, &ds.meta, &edit).is_err() {
            continue;
        }
        let n = counter(ann) + 1;
        ann.extra.insert(COUNTER.into(), n.into());
        autosave.save(key, ann);
        writeln!(out, "edit {} {n}", key.frame).unwrap();
        out.flush().unwrap();
        std::thread::sleep(Duration::from_micros(500));
    }
}

/// One edit the child reported, when the parent read it.
struct Reported {
    at: Instant,
    frame: String,
    n: u64,
}

#[cfg(unix)]
#[test]
fn sigkill_during_a_burst_never_leaves_a_broken_file() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    dataset(root);
    // What a kill in the middle of a write leaves: a truncated temporary file beside the
    // annotations. (The kills below leave such files too, when one lands inside a write.)
    let annotations = root.join("sequences/A-W4/annotations");
    std::fs::create_dir_all(&annotations).unwrap();
    std::fs::write(
        annotations.join(".stemmark-killed.tmp"),
        b"{\"schema_version\": 1, \"ima",
    )
    .unwrap();
    let exe = std::env::current_exe().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2017);
    let mut longest_durable_check = 0;
    let mut temp_files = std::collections::BTreeSet::new();
    for round in 0..KILLS {
        // Mostly short bursts (kills early in a write), some long enough to check durability.
        let delay = if round % 6 == 5 {
            Duration::from_millis(rng.random_range(1700..2300))
        } else {
            Duration::from_millis(rng.random_range(5..700))
        };
        let mut child = Command::new(&exe)
            .args(["burst_child", "--exact", "--nocapture", "--test-threads=1"])
            .env(CHILD_ENV, root)
            .env(SEED_ENV, round.to_string())
            // Odd rounds write far more often than the default, so that more kills land
            // inside a write.
            .env(QUIET_ENV, if round % 2 == 0 { "250" } else { "10" })
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let reported: Arc<Mutex<Vec<Reported>>> = Arc::default();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let reader = {
            let reported = Arc::clone(&reported);
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    let Ok(line) = line else { break };
                    // The harness prints "test burst_child ... " before the test's own output.
                    if line.ends_with("ready") {
                        let _ = ready_tx.send(());
                    }
                    let mut parts = line.split_whitespace();
                    if parts.next() != Some("edit") {
                        continue;
                    }
                    let (Some(frame), Some(n)) = (parts.next(), parts.next()) else {
                        continue;
                    };
                    reported.lock().unwrap().push(Reported {
                        at: Instant::now(),
                        frame: frame.to_owned(),
                        n: n.parse().unwrap(),
                    });
                }
            })
        };
        ready_rx
            .recv_timeout(Duration::from_secs(30))
            .expect("the child did not start");
        std::thread::sleep(delay);
        let killed_at = Instant::now();
        child.kill().unwrap(); // SIGKILL
        let status = child.wait().unwrap();
        assert!(
            !status.success(),
            "round {round}: the child ended by itself"
        );
        reader.join().unwrap();

        // Every annotation file parses and validates; leftover temporary files are ignored.
        let ds = Dataset::open(root).unwrap();
        let seq = &ds.sequences[0];
        assert_eq!(seq.frames.len(), FRAMES.len());
        let reported = reported.lock().unwrap();
        for frame in &seq.frames {
            let ann = ds
                .load_annotation(seq, frame)
                .unwrap_or_else(|e| panic!("round {round}: {e}"));
            let on_disk = counter(&ann);
            let durable = reported
                .iter()
                .filter(|r| r.frame == frame.name && r.at + DURABLE_AFTER <= killed_at)
                .map(|r| r.n)
                .max();
            if let Some(durable) = durable {
                assert!(
                    on_disk >= durable,
                    "round {round}: frame {} holds edit {on_disk}, but edit {durable} was handed \
                     over more than {DURABLE_AFTER:?} before the kill",
                    frame.name
                );
                longest_durable_check = longest_durable_check.max(durable);
            }
        }
        let report = validate_dataset(root);
        assert!(report.is_ok(), "round {round}: {report:?}");
        // Every file was written by stemmark: nothing to report as changed by someone else.
        let changed = changed_since_last_session(&ds);
        assert!(
            changed.is_empty(),
            "round {round}: reported as changed: {changed:?}"
        );
        temp_files.extend(
            std::fs::read_dir(seq.dir.join("annotations"))
                .unwrap()
                .filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|name| name.ends_with(".tmp")),
        );
    }
    assert!(
        longest_durable_check > 0,
        "no round ran long enough to check that edits are durable"
    );
    // Not asserted (timing-dependent), but shown when the test is run with --nocapture.
    println!(
        "{} temporary files left by killed writes, all ignored",
        temp_files.len() - 1
    );
}
