//! Speed figures of running the model and of review mode, on the real workbench driven by
//! egui_kittest (no GPU: texture uploads are not included): the likelihood overlay after "Run
//! model" on a frame (the model loaded first, and loaded already), frame switches with the
//! predictions of the sequence in memory and review mode open against plain ones, and UI frames
//! while the error gallery of 1,000 crops scrolls.
//!
//! `cargo run --release --example review_timing`

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use egui::{Event, Modifiers, MouseWheelUnit, Pos2, TouchPhase, Vec2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use stemmark::dataset::{Dataset, FrameStatus, Plant};
use stemmark::geometry::Point;
use stemmark::gui::{Command, Source, Workbench};
use stemmark::synthetic::{SynthConfig, generate_dataset};

#[path = "support/workbench.rs"]
mod workbench;
use workbench::percentile;

const FRAMES: usize = 12;

/// One generated 1296×966 sequence of `FRAMES` frames, all done; the first two carry 500
/// annotated points each on a grid, so that a cut-off above every score leaves 1,000 false
/// negatives there.
fn dataset(root: &Path) {
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames: FRAMES,
        fields: Default::default(),
        name: "review-timing".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, root, &|_, _| {}).unwrap();
    let dataset = Dataset::open(root).unwrap();
    let seq = dataset.sequence("A-W4").unwrap();
    for (k, frame) in seq.frames.iter().enumerate() {
        let mut ann = dataset.load_annotation(seq, frame).unwrap();
        ann.status = FrameStatus::Done;
        if k < 2 {
            ann.plants = (0..500u64)
                .map(|i| {
                    let p =
                        Point::new(20.0 + (i % 25) as f64 * 50.0, 20.0 + (i / 25) as f64 * 46.0);
                    Plant::point(i + 1, "sugar_beet", p)
                })
                .collect();
        }
        dataset.save_annotation(seq, frame, &ann).unwrap();
    }
}

fn wait(h: &mut Harness<'_, Workbench>, done: impl Fn(&Workbench) -> bool) {
    workbench::wait_within(h, Duration::from_secs(300), done);
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Runs the model on the frame on screen; milliseconds until its overlay is drawn.
fn run_model_on_frame(h: &mut Harness<'_, Workbench>) -> f64 {
    let t = Instant::now();
    h.state_mut().queue(Command::RunModelOnFrame);
    h.step();
    wait(h, |a| a.prediction_overlay_on_screen());
    ms(t)
}

/// Switches frames ten times (next frame, after the prefetch had time); the switch's time to
/// the frame on screen, and to the frame with its prediction overlay (when `overlay`).
fn switches(h: &mut Harness<'_, Workbench>, overlay: bool) -> (Vec<f64>, Vec<f64>) {
    let (mut frame, mut with_overlay) = (Vec::new(), Vec::new());
    h.state_mut().go_to(0, 2);
    wait(h, |a| a.frame_on_screen());
    for _ in 0..9 {
        std::thread::sleep(Duration::from_millis(500));
        h.step();
        let t = Instant::now();
        h.state_mut().queue(Command::NextFrame);
        h.step();
        wait(h, |a| a.frame_on_screen());
        let s = h.state().last_switch().unwrap();
        if s.prefetched {
            frame.push(s.on_screen_ms.unwrap());
        }
        if overlay {
            wait(h, |a| {
                a.prediction_overlay_on_screen() && a.review_outcomes().is_some()
            });
            with_overlay.push(ms(t));
        }
    }
    (frame, with_overlay)
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("timing");
    dataset(&root);
    let app = Workbench::new(Source::Path(root)).unwrap();
    let mut h = Harness::builder()
        .with_size(Vec2::new(1440.0, 1000.0))
        .with_max_steps(10)
        .build_ui_state(|ui, app: &mut Workbench| app.ui(ui), app);
    wait(&mut h, |a| !a.is_opening() && a.frame_on_screen());
    h.state_mut().go_to(0, 2);
    wait(&mut h, |a| a.frame_on_screen());

    // Plain frame switches first: no model, no review.
    let (plain, _) = switches(&mut h, false);

    // "Run model" on a frame: the first loads the built-in model, the second has it.
    h.state_mut().go_to(0, 2);
    wait(&mut h, |a| a.frame_on_screen());
    let first = run_model_on_frame(&mut h);
    h.state_mut().go_to(0, 3);
    wait(&mut h, |a| a.frame_on_screen());
    let second = run_model_on_frame(&mut h);
    println!(
        "Run model on a frame to its overlay on screen: {first:.0} ms with the model loading, \
         {second:.0} ms with it loaded"
    );

    // The whole sequence, then review mode: switches with the predictions in memory.
    h.state_mut().queue(Command::RunModelOnSequence);
    h.step();
    wait(&mut h, |a| {
        !a.is_model_busy() && a.predicted_frames() == FRAMES
    });
    h.state_mut().queue(Command::ToggleReview);
    h.step();
    wait(&mut h, |a| a.review_outcomes().is_some());
    let (reviewed, with_overlay) = switches(&mut h, true);
    println!(
        "frame switch, prefetched, plain: median {:.1} ms, max {:.1} ms ({} switches)",
        percentile(plain.clone(), 0.5),
        percentile(plain.clone(), 1.0),
        plain.len()
    );
    println!(
        "frame switch, prefetched, review mode with predictions: median {:.1} ms, max {:.1} ms \
         ({} switches); with the overlay and outcomes of the new frame: median {:.1} ms, max \
         {:.1} ms",
        percentile(reviewed.clone(), 0.5),
        percentile(reviewed.clone(), 1.0),
        reviewed.len(),
        percentile(with_overlay.clone(), 0.5),
        percentile(with_overlay, 1.0)
    );

    // The gallery: a cut-off above every score leaves every annotated SEP a false negative.
    h.state_mut().go_to(0, 0);
    wait(&mut h, |a| a.frame_on_screen());
    h.state_mut().set_review_cut(40.0, 2.0);
    h.state_mut().queue(Command::ToggleGallery);
    h.step();
    let t = Instant::now();
    wait(&mut h, |a| {
        let (open, _, complete) = a.gallery_state();
        open && complete
    });
    let (_, crops, _) = h.state().gallery_state();
    println!("gallery: {crops} crops cut in {:.0} ms", ms(t));
    let first_crop = h.state().review_errors()[0];
    let at = h
        .get_by_label(&stemmark::gui::review::gallery_label(&first_crop))
        .rect()
        .center();
    h.event(Event::PointerMoved(Pos2::new(at.x, at.y)));
    h.step();
    let mut times = Vec::new();
    for i in 0..240 {
        let down = if (i / 60) % 2 == 0 { -60.0 } else { 60.0 };
        h.event(Event::MouseWheel {
            unit: MouseWheelUnit::Point,
            delta: Vec2::new(0.0, down),
            phase: TouchPhase::Move,
            source: egui::MouseWheelSource::Unknown,
            modifiers: Modifiers::NONE,
        });
        let t = Instant::now();
        h.step();
        times.push(ms(t));
        if i == 59 {
            // Scrolled down a screenful or more: the first crop moved up or out of the rows drawn.
            let label = stemmark::gui::review::gallery_label(&first_crop);
            let moved = h
                .query_by_label(&label)
                .is_none_or(|n| n.rect().center().y < at.y - 100.0);
            assert!(moved, "the gallery did not scroll");
        }
    }
    let median = percentile(times.clone(), 0.5);
    let p95 = percentile(times.clone(), 0.95);
    println!(
        "gallery of {crops} crops scrolling: UI frame median {median:.2} ms, p95 {p95:.2} ms, max \
         {:.2} ms ({:.0} fps at the median, {:.0} at p95)",
        percentile(times, 1.0),
        1e3 / median,
        1e3 / p95
    );
}
