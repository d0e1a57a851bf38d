//! Messages for the user: the log in the side panel (also written to the tracing log) and the one
//! refusal, error or hint shown over the canvas.

use std::time::Instant;

/// How many messages the side panel keeps.
const KEPT: usize = 50;

/// A message for the user.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub text: String,
    pub level: Level,
    pub at: Instant,
}

impl Message {
    pub fn new(level: Level, text: String) -> Self {
        Self {
            text,
            level,
            at: Instant::now(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
    Error,
}

/// The message log and the canvas message.
#[derive(Default)]
pub struct Messages {
    log: Vec<Message>,
    /// A refusal or error shown on the canvas until the next edit; hints fade.
    canvas: Option<Message>,
}

impl Messages {
    /// Adds a message to the log (and to the tracing log).
    pub fn push(&mut self, level: Level, text: String) {
        match level {
            Level::Error => tracing::error!("{text}"),
            Level::Warning => tracing::warn!("{text}"),
            Level::Info => tracing::info!("{text}"),
        }
        self.log.push(Message::new(level, text));
        if self.log.len() > KEPT {
            self.log.remove(0);
        }
    }

    pub fn log(&self) -> &[Message] {
        &self.log
    }

    pub fn canvas(&self) -> Option<&Message> {
        self.canvas.as_ref()
    }

    /// Shows an error over the canvas (kept until the next edit or frame).
    pub fn canvas_error(&mut self, text: String) {
        self.canvas = Some(Message::new(Level::Error, text));
    }

    /// Shows a hint over the canvas (it fades).
    pub fn canvas_info(&mut self, text: String) {
        self.canvas = Some(Message::new(Level::Info, text));
    }

    pub fn clear_canvas(&mut self) {
        self.canvas = None;
    }
}
