//! SIGTERM, SIGINT and SIGHUP close the window the way its close button does, so that every edit
//! handed to autosave is on disk before the process ends; a second signal ends it at once.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

use super::jobs::Repaint;

/// Set once a termination signal arrived: the next UI frame closes the window.
#[derive(Clone, Default)]
pub struct StopRequest(Arc<AtomicBool>);

impl StopRequest {
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    fn set(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

/// Starts the thread that turns termination signals into a [`StopRequest`] (and wakes the UI).
pub fn watch_signals(repaint: Repaint) -> std::io::Result<StopRequest> {
    let mut signals = Signals::new([SIGTERM, SIGINT, SIGHUP])?;
    let stop = StopRequest::default();
    let thread_stop = stop.clone();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            for signal in signals.forever() {
                if thread_stop.is_set() {
                    tracing::warn!("signal {signal} again: ending without waiting for autosave");
                    std::process::exit(128 + signal);
                }
                tracing::info!("signal {signal}: closing; autosave writes every edit first");
                thread_stop.set();
                repaint.request();
            }
        })?;
    Ok(stop)
}
