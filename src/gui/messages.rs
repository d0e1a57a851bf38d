//! Messages for the user: the log in the side panel (also written to the tracing log) and the one
//! refusal, error or hint shown over the canvas.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::annotate::{FrameKey, SaveProblem};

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

impl Level {
    /// How long a message of this level stays over the canvas.
    pub fn canvas_duration(self) -> Duration {
        match self {
            Self::Info => Duration::from_secs(3),
            Self::Warning | Self::Error => Duration::from_secs(8),
        }
    }
}

/// The message log and the canvas message.
#[derive(Default)]
pub struct Messages {
    log: Vec<Message>,
    /// A refusal or error shown on the canvas until the next edit; hints fade.
    canvas: Option<Message>,
    /// Frames whose last write failed, and why.
    save_problems: BTreeMap<FrameKey, SaveProblem>,
}

impl Messages {
    /// Adds a message to the log (and to the tracing log), starting it with a capital letter.
    pub fn push(&mut self, level: Level, text: String) {
        let text = capitalized(text);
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

    /// The message over the canvas, while it is shown: hints for a few seconds, refusals and
    /// errors a little longer (or until the next edit).
    pub fn canvas(&self) -> Option<&Message> {
        self.canvas_at(Instant::now())
    }

    /// [`Self::canvas`] as of `now`.
    pub fn canvas_at(&self, now: Instant) -> Option<&Message> {
        self.canvas
            .as_ref()
            .filter(|m| now.saturating_duration_since(m.at) <= m.level.canvas_duration())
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

    /// A write of `key` failed: said (logged) once while the problem lasts, not at each retry.
    pub fn save_failed(&mut self, key: &FrameKey, problem: SaveProblem, text: String) {
        let known = self.save_problems.values().any(|p| *p == problem);
        self.save_problems.insert(key.clone(), problem);
        if !known {
            self.push(Level::Error, text);
        }
    }

    /// `key` is on disk: its problem is over.
    pub fn saved(&mut self, key: &FrameKey) {
        if self.save_problems.remove(key).is_some() && self.save_problems.is_empty() {
            self.push(
                Level::Info,
                "Saving works again: every edit is on disk".into(),
            );
        }
    }

    /// What the status bar says while a write keeps failing ("Not saved: disk full").
    pub fn save_status(&self) -> Option<String> {
        let mut problems: Vec<String> =
            self.save_problems.values().map(|p| p.to_string()).collect();
        problems.dedup();
        if problems.is_empty() {
            return None;
        }
        let frames = self.save_problems.len();
        Some(format!(
            "Not saved: {} ({})",
            problems.join(", "),
            count(frames, "frame", "frames")
        ))
    }
}

/// `n` and the noun in the number it needs: "1 frame", "2 frames", "170,000 plants" (digits
/// grouped by three from 10,000 on).
pub fn count(n: usize, one: &str, many: &str) -> String {
    format!("{} {}", grouped(n), if n == 1 { one } else { many })
}

/// `n` with its digits grouped by three from 10,000 on: "9999", "10,000", "170,000".
pub fn grouped(n: usize) -> String {
    let digits = n.to_string();
    if n < 10_000 {
        return digits;
    }
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// The text with its first letter upper case ("cannot save" → "Cannot save").
fn capitalized(text: String) -> String {
    let mut chars = text.chars();
    match chars.next() {
        Some(first) if first.is_lowercase() => first.to_uppercase().chain(chars).collect(),
        _ => text,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_group_their_digits_from_ten_thousand_on() {
        assert_eq!(count(1, "plant", "plants"), "1 plant");
        assert_eq!(count(9999, "plant", "plants"), "9999 plants");
        assert_eq!(count(10_000, "plant", "plants"), "10,000 plants");
        assert_eq!(count(170_000, "plant", "plants"), "170,000 plants");
        assert_eq!(grouped(1_234_567), "1,234,567");
    }

    #[test]
    fn canvas_messages_time_out_and_save_problems_are_said_once() {
        let mut m = Messages::default();
        m.canvas_error("Refused: outside the image".into());
        let at = m.canvas().map(|c| c.at).unwrap();
        assert!(m.canvas_at(at + Duration::from_secs(5)).is_some());
        assert!(m.canvas_at(at + Duration::from_secs(9)).is_none());
        m.canvas_info("Nothing to undo".into());
        let at = m.canvas().map(|c| c.at).unwrap();
        assert!(m.canvas_at(at + Duration::from_secs(4)).is_none());

        let a = FrameKey::new("A-W4", "0001");
        let b = FrameKey::new("A-W4", "0002");
        for _ in 0..5 {
            m.save_failed(
                &a,
                SaveProblem::DiskFull,
                "cannot save frame A-W4/0001".into(),
            );
        }
        m.save_failed(
            &b,
            SaveProblem::DiskFull,
            "cannot save frame A-W4/0002".into(),
        );
        assert_eq!(m.log().len(), 1, "said once: {:?}", m.log());
        assert_eq!(m.log()[0].text, "Cannot save frame A-W4/0001");
        assert_eq!(
            m.save_status().as_deref(),
            Some("Not saved: disk full (2 frames)")
        );
        m.saved(&a);
        assert_eq!(
            m.save_status().as_deref(),
            Some("Not saved: disk full (1 frame)")
        );
        m.saved(&b);
        assert_eq!(m.save_status(), None);
        assert!(
            m.log()
                .last()
                .unwrap()
                .text
                .starts_with("Saving works again")
        );
    }
}
