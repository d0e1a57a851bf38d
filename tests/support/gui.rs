//! The kittest harness of the real workbench, shared by the GUI test files.

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use stemmark::gui::Workbench;

/// The workbench in a `width`×`height` window.
pub fn harness(app: Workbench, width: f32, height: f32) -> Harness<'static, Workbench> {
    Harness::builder()
        .with_size(egui::Vec2::new(width, height))
        .with_max_steps(20)
        .build_ui_state(|ui, app: &mut Workbench| app.ui(ui), app)
}

/// Steps the UI until `done` holds (background threads need real time), at most two minutes;
/// a timeout names `what` and the workbench's messages.
pub fn wait(h: &mut Harness<'_, Workbench>, what: &str, done: impl Fn(&Workbench) -> bool) {
    wait_for(h, what, Duration::from_secs(120), done);
}

/// [`wait`] with another time limit.
pub fn wait_for(
    h: &mut Harness<'_, Workbench>,
    what: &str,
    limit: Duration,
    done: impl Fn(&Workbench) -> bool,
) {
    let start = Instant::now();
    while !done(h.state()) {
        let messages: Vec<String> = h
            .state()
            .messages()
            .iter()
            .map(|m| m.text.clone())
            .collect();
        assert!(
            start.elapsed() < limit,
            "timed out waiting for {what}; messages: {messages:?}"
        );
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
}

/// One sequence, A-W4, of `frames` generated 480×320 frames in `dir/data`, predicted by the real
/// `stemmark predict` into `dir/pred` (with `--save-maps` if `save_maps`).
pub fn predicted_dataset(
    dir: &std::path::Path,
    name: &str,
    frames: usize,
    save_maps: bool,
) -> (std::path::PathBuf, std::path::PathBuf) {
    use stemmark::synthetic::{SynthConfig, generate_dataset};
    let root = dir.join("data");
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames,
        width: 480,
        height: 320,
        fields: Default::default(),
        name: name.into(),
        ..SynthConfig::default()
    };
    generate_dataset(&config, &root, &|_, _| {}).unwrap();
    let pred = dir.join("pred");
    let mut cmd = assert_cmd::Command::cargo_bin("stemmark").unwrap();
    cmd.arg("predict").arg(&root).arg("--out").arg(&pred);
    if save_maps {
        cmd.arg("--save-maps");
    }
    cmd.assert().success();
    (root, pred)
}
