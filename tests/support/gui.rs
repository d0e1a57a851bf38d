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
    let start = Instant::now();
    while !done(h.state()) {
        let messages: Vec<String> = h
            .state()
            .messages()
            .iter()
            .map(|m| m.text.clone())
            .collect();
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "timed out waiting for {what}; messages: {messages:?}"
        );
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
}
