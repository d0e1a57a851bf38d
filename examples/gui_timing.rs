//! Speed figures of the workbench, measured on the real app driven by egui_kittest (no GPU: the
//! texture upload is not included): frame switch prefetched and not, a UI frame while panning
//! and zooming with 500 annotations, the ground-truth overlay after a σ change, and the frame
//! cache over a 300-frame walk.
//!
//! `cargo run --release --example gui_timing`

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use stemmark::dataset::{FrameAnnotation, FrameStatus, Plant, save_annotation_file};
use stemmark::geometry::Point;
use stemmark::gui::overlay::{DistanceCache, OverlayRequest, render};
use stemmark::gui::{Command, Source, Workbench};
use stemmark::synthetic::{SynthConfig, generate_dataset};

#[path = "support/workbench.rs"]
mod workbench;
use workbench::percentile;

const FRAMES: usize = 300;

/// One generated 1296×966 sequence of 4 frames, hard-linked into 300 frames; 500 plants on the
/// first frame.
fn dataset(root: &Path) {
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames: 4,
        fields: Default::default(),
        name: "timing".into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, root, &|_, _| {}).unwrap();
    let seq = root.join("sequences/A-W4");
    for k in 4..FRAMES {
        for sub in ["rgb", "nir"] {
            let from = seq.join(format!("{sub}/{:06}.png", k % 4));
            std::fs::hard_link(&from, seq.join(format!("{sub}/{k:06}.png"))).unwrap();
        }
    }
    let mut ann = FrameAnnotation::new(stemmark::dataset::ImageSize {
        width: 1296,
        height: 966,
    });
    ann.status = FrameStatus::InProgress;
    for i in 0..500u64 {
        let x = 20.0 + (i % 25) as f64 * 50.0;
        let y = 20.0 + (i / 25) as f64 * 46.0;
        ann.plants
            .push(Plant::point(i + 1, "sugar_beet", Point::new(x, y)));
    }
    for k in 0..FRAMES {
        let path = seq.join(format!("annotations/{k:06}.json"));
        let mut a = ann.clone();
        if k > 0 {
            a.plants.clear();
            a.status = FrameStatus::Unlabelled;
        }
        save_annotation_file(&path, &a, None, None).unwrap();
    }
}

fn wait(h: &mut Harness<'_, Workbench>, done: impl Fn(&Workbench) -> bool) {
    workbench::wait_within(h, Duration::from_secs(120), done);
}

fn main() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("timing");
    dataset(&root);
    let app = Workbench::new(Source::Path(root)).unwrap();
    let mut h = Harness::builder()
        .with_size(egui::Vec2::new(1440.0, 900.0))
        .with_max_steps(10)
        .build_ui_state(|ui, app: &mut Workbench| app.ui(ui), app);
    wait(&mut h, |a| !a.is_opening() && a.frame_on_screen());
    // Opening lands on the first frame not done (frame 2); go to the one with 500 plants.
    h.state_mut().go_to(0, 0);
    wait(&mut h, |a| a.frame_on_screen());
    assert_eq!(h.state().current_annotation().unwrap().plants.len(), 500);

    // Pan and zoom with 500 annotations: the time of one UI frame.
    let centre = Pos2::new(720.0, 450.0);
    let mut times = Vec::new();
    h.event(Event::PointerMoved(centre));
    h.step();
    h.event(Event::PointerButton {
        pos: centre,
        button: PointerButton::Middle,
        pressed: true,
        modifiers: Modifiers::NONE,
    });
    for i in 0..240 {
        if i % 40 == 20 {
            h.state_mut().queue(Command::ZoomIn);
        }
        if i % 40 == 0 && i > 0 {
            h.state_mut().queue(Command::ZoomOut);
        }
        let pos = centre + egui::Vec2::new((i % 60) as f32 * 3.0, (i % 30) as f32 * 2.0);
        h.event(Event::PointerMoved(pos));
        let t = Instant::now();
        h.step();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    println!(
        "pan/zoom with 500 plants: UI frame median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
        percentile(times.clone(), 0.5),
        percentile(times.clone(), 0.95),
        percentile(times, 1.0)
    );

    // Frame switches: prefetched (the next frame is loaded ahead) and not (a far jump).
    let mut prefetched = Vec::new();
    let mut cold = Vec::new();
    for i in 0..10 {
        std::thread::sleep(Duration::from_millis(400)); // let the prefetch finish
        h.state_mut().queue(Command::NextFrame);
        h.step();
        wait(&mut h, |a| a.frame_on_screen());
        let s = h.state().last_switch().unwrap();
        (if s.prefetched {
            &mut prefetched
        } else {
            &mut cold
        })
        .push(s.on_screen_ms.unwrap());
        std::thread::sleep(Duration::from_millis(400));
        h.state_mut().go_to(0, 100 + i * 17);
        h.step();
        wait(&mut h, |a| a.frame_on_screen());
        let s = h.state().last_switch().unwrap();
        (if s.prefetched {
            &mut prefetched
        } else {
            &mut cold
        })
        .push(s.on_screen_ms.unwrap());
        h.state_mut().go_to(0, i + 1);
        h.step();
        wait(&mut h, |a| a.frame_on_screen());
    }
    println!(
        "frame switch, prefetched: median {:.1} ms, max {:.1} ms ({} switches)",
        percentile(prefetched.clone(), 0.5),
        percentile(prefetched.clone(), 1.0),
        prefetched.len()
    );
    println!(
        "frame switch, not prefetched: median {:.1} ms, max {:.1} ms ({} switches)",
        percentile(cold.clone(), 0.5),
        percentile(cold.clone(), 1.0),
        cold.len()
    );

    // The overlay after a σ change, at the network's resolution and while dragging.
    let seps: Vec<Point> = (0..500)
        .map(|i| Point::new(20.0 + (i % 25) as f64 * 50.0, 20.0 + (i / 25) as f64 * 46.0))
        .collect();
    for coarse in [1, 2] {
        let mut ms = Vec::new();
        // As the overlay thread does: the SEPs stay, σ changes (the first σ pays the distances).
        let mut cache = DistanceCache::default();
        for sigma in [5.0, 17.0, 30.0, 60.0] {
            let request = OverlayRequest {
                revision: 0,
                width: 1296,
                height: 966,
                seps: seps.clone(),
                sigma_px: sigma,
                network_downsample: 2,
                coarse,
            };
            let t = Instant::now();
            render(&request, &mut cache).unwrap();
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        println!(
            "overlay, 500 SEPs, sigma 5/17/30/60 px, {}: {}",
            if coarse == 1 {
                "648x483 (network input)"
            } else {
                "324x241 (while dragging)"
            },
            ms.iter()
                .map(|m| format!("{m:.1} ms"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }

    // Memory over a 300-frame walk: the cache stays within its limit.
    h.state_mut().go_to(0, 0);
    let mut peak = (0, 0);
    for _ in 0..FRAMES - 1 {
        h.state_mut().queue(Command::NextFrame);
        h.step();
        wait(&mut h, |a| a.frame_on_screen());
        let usage = h.state().cache_usage();
        peak = (peak.0.max(usage.0), peak.1.max(usage.1));
    }
    println!(
        "300-frame walk: cache peak {} MiB in {} frames (limit {} MiB); frame {}",
        peak.0 >> 20,
        peak.1,
        stemmark::gui::loader::DEFAULT_CACHE_BYTES >> 20,
        h.state().current_key().unwrap()
    );
    if let Ok(status) = std::fs::read_to_string("/proc/self/status")
        && let Some(line) = status.lines().find(|l| l.starts_with("VmHWM"))
    {
        println!(
            "process peak resident memory: {}",
            line.trim_start_matches("VmHWM:").trim()
        );
    }
}
