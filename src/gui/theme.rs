//! Every colour the workbench paints, in one place.

use egui::Color32;

use crate::dataset::ClassDef;

/// Fallback class colours, used when `dataset.json` gives none (or an unreadable one).
const CLASS_FALLBACK: [Color32; 6] = [
    Color32::from_rgb(46, 204, 64),
    Color32::from_rgb(255, 133, 27),
    Color32::from_rgb(240, 18, 190),
    Color32::from_rgb(0, 116, 217),
    Color32::from_rgb(255, 220, 0),
    Color32::from_rgb(127, 219, 255),
];

/// The Okabe–Ito palette (orange, sky blue, reddish purple, bluish green, yellow, blue,
/// vermilion): told apart with every common colour-vision deficiency, and none of them the green
/// of leaves. Class `i` takes colour `i`.
const CLASS_SAFE: [Color32; 7] = [
    Color32::from_rgb(230, 159, 0),
    Color32::from_rgb(86, 180, 233),
    Color32::from_rgb(204, 121, 167),
    Color32::from_rgb(0, 158, 115),
    Color32::from_rgb(240, 228, 66),
    Color32::from_rgb(0, 114, 178),
    Color32::from_rgb(213, 94, 0),
];

/// Outline drawn around every marker so it reads on soil and on leaves.
pub const MARKER_OUTLINE: Color32 = Color32::from_rgb(10, 10, 10);
/// A light ring outside the dark outline, so markers also read on dark soil and in the NIR view.
pub const MARKER_HALO: Color32 = Color32::from_rgb(250, 250, 250);
/// Selected plants.
pub const SELECTION: Color32 = Color32::from_rgb(255, 255, 255);
/// Uncertain plants: drawn hollow, with this dashed ring.
pub const UNCERTAIN: Color32 = Color32::from_rgb(255, 235, 59);
/// Proposals copied from the previous frame, not accepted yet.
pub const PROPOSAL: Color32 = Color32::from_rgb(0, 229, 255);
/// SEPs predicted by the model (not annotations): hollow diamonds with a dark outline.
pub const PREDICTION: Color32 = Color32::from_rgb(255, 48, 48);
/// The colour map of the predicted likelihood overlay (viridis, so that it reads apart from the
/// ground truth's magma when both are shown).
pub const PREDICTION_MAP: colorous::Gradient = colorous::VIRIDIS;
/// The diverging colour map of review mode's difference map (prediction − ground truth): blue
/// where the prediction falls short, orange where it exceeds, white where they agree. Blue
/// against orange stays apart with every common colour-vision deficiency, and the two ends have
/// about the same lightness (CIE L* 52 and 55), so neither side looks larger.
pub const DIFFERENCE_BELOW: [u8; 3] = [49, 130, 189];
pub const DIFFERENCE_ZERO: [u8; 3] = [255, 255, 255];
pub const DIFFERENCE_ABOVE: [u8; 3] = [230, 85, 13];
/// The polygon being drawn.
pub const DRAWING: Color32 = Color32::from_rgb(255, 255, 255);
/// The box of a box selection.
pub const BOX_SELECT: Color32 = Color32::from_rgb(120, 180, 255);
/// Background of the canvas outside the image.
pub const CANVAS_BACKGROUND: Color32 = Color32::from_rgb(24, 24, 24);
/// Behind a note on the canvas (the plants drawn as dots): dark, mostly opaque.
pub const CANVAS_NOTE_BACKGROUND: Color32 = Color32::from_rgba_premultiplied(0, 0, 0, 200);
/// Messages on the canvas: refusals and errors.
pub const ERROR_TEXT: Color32 = Color32::from_rgb(255, 120, 110);
pub const ERROR_BACKGROUND: Color32 = Color32::from_rgba_premultiplied(40, 0, 0, 220);
/// Behind the NDVI legend.
pub const LEGEND_BACKGROUND: Color32 = Color32::from_rgba_premultiplied(0, 0, 0, 170);
/// Information messages (saved, opened, …).
pub const INFO_TEXT: Color32 = Color32::from_rgb(220, 220, 220);
pub const WARNING_TEXT: Color32 = Color32::from_rgb(255, 200, 90);
/// Frame status marks in the frame list.
pub const STATUS_UNLABELLED: Color32 = Color32::from_rgb(150, 150, 150);
pub const STATUS_IN_PROGRESS: Color32 = Color32::from_rgb(255, 200, 90);
pub const STATUS_DONE: Color32 = Color32::from_rgb(46, 204, 64);
pub const STATUS_REVIEWED: Color32 = Color32::from_rgb(127, 219, 255);

/// The colour of class `index` of the dataset: its `#rrggbb` colour, else a fallback by index.
pub fn class_color(class: Option<&ClassDef>, index: usize) -> Color32 {
    class
        .and_then(|c| c.color.as_deref())
        .and_then(parse_hex)
        .unwrap_or(CLASS_FALLBACK[index % CLASS_FALLBACK.len()])
}

/// The colour of class `index`: from the colour-blind-safe palette, or the dataset's own.
pub fn class_color_in(class: Option<&ClassDef>, index: usize, safe_palette: bool) -> Color32 {
    if safe_palette {
        CLASS_SAFE[index % CLASS_SAFE.len()]
    } else {
        class_color(class, index)
    }
}

/// `#rrggbb` to a colour; `None` for anything else.
pub fn parse_hex(text: &str) -> Option<Color32> {
    let hex = text.strip_prefix('#')?;
    if hex.len() != 6 || !hex.is_ascii() {
        return None;
    }
    let channel = |i: usize| u8::from_str_radix(hex.get(i..i + 2)?, 16).ok();
    Some(Color32::from_rgb(channel(0)?, channel(2)?, channel(4)?))
}

/// An opaque RGB colour from three bytes (for colour maps computed elsewhere).
pub fn rgb(r: u8, g: u8, b: u8) -> Color32 {
    Color32::from_rgb(r, g, b)
}

/// The same colour with alpha `a` (unmultiplied).
pub fn with_alpha(color: Color32, a: u8) -> Color32 {
    Color32::from_rgba_unmultiplied(color.r(), color.g(), color.b(), a)
}

/// The colour that marks a frame status.
/// The text colour of a message of `level`.
pub fn level_color(level: crate::gui::messages::Level) -> Color32 {
    use crate::gui::messages::Level;
    match level {
        Level::Info => INFO_TEXT,
        Level::Warning => WARNING_TEXT,
        Level::Error => ERROR_TEXT,
    }
}

pub fn status_color(status: crate::dataset::FrameStatus) -> Color32 {
    use crate::dataset::FrameStatus;
    match status {
        FrameStatus::Unlabelled => STATUS_UNLABELLED,
        FrameStatus::InProgress => STATUS_IN_PROGRESS,
        FrameStatus::Done => STATUS_DONE,
        FrameStatus::Reviewed => STATUS_REVIEWED,
    }
}

// Review mode: outcomes at the chosen threshold and cut-off, told apart by shape as well as by
// colour (Okabe–Ito colours, which colour-blind readers tell apart), each with a dark outline.
/// A predicted SEP matched to an annotated one (diamond, with a line to its SEP).
pub const REVIEW_TP: Color32 = Color32::from_rgb(86, 180, 233);
/// A predicted SEP that matches nothing (a cross).
pub const REVIEW_FP: Color32 = Color32::from_rgb(230, 159, 0);
/// An annotated SEP no prediction found (a ring).
pub const REVIEW_FN: Color32 = Color32::from_rgb(240, 228, 66);
/// A prediction near an uncertain annotation: neither counted nor missed (a small grey diamond).
pub const REVIEW_IGNORED: Color32 = Color32::from_rgb(170, 170, 170);
/// Errors of the compared set (B) that the reviewed one does not make, drawn as squares:
/// Okabe–Ito reddish purple.
pub const REVIEW_ONLY_B: Color32 = Color32::from_rgb(204, 121, 167);
/// The compared set's PR curve (dashed): Okabe–Ito vermilion.
pub const REVIEW_COMPARED_CURVE: Color32 = Color32::from_rgb(213, 94, 0);
/// The review panel's PR curves, one colour per distance threshold (Okabe–Ito blue, orange,
/// bluish green, reddish purple: told apart with any colour vision).
pub const PR_CURVES: [Color32; 4] = [
    Color32::from_rgb(0, 114, 178),
    Color32::from_rgb(230, 159, 0),
    Color32::from_rgb(0, 158, 115),
    Color32::from_rgb(204, 121, 167),
];
/// The error gallery's crop pixels outside the frame, and a crop not cut yet: dark grey.
pub const GALLERY_OUTSIDE: Color32 = Color32::from_gray(40);

// The map view: maps A and B in two Okabe–Ito colours (and two marker shapes), the lines joining
// matched pairs, the footprint of the frame on screen, and the landmark clicked.
/// Landmarks of map A, the reference (circles).
pub const MAP_A: Color32 = Color32::from_rgb(0, 114, 178);
/// Landmarks of map B, the map scored against A (diamonds).
pub const MAP_B: Color32 = Color32::from_rgb(213, 94, 0);
/// The line joining a matched pair.
pub const MAP_MATCH: Color32 = Color32::from_rgb(0, 158, 115);
/// The ground footprint of the frame on screen.
pub const MAP_FOOTPRINT: Color32 = Color32::from_rgb(204, 121, 167);
/// Uncertain landmarks, left out of the comparison.
pub const MAP_UNCERTAIN: Color32 = Color32::from_rgb(150, 150, 150);
/// The landmark clicked in the map, and its SEP on the canvas.
pub const MAP_HIGHLIGHT: Color32 = Color32::from_rgb(240, 228, 66);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_colours_parse_and_bad_ones_fall_back() {
        assert_eq!(
            parse_hex("#2ecc40"),
            Some(Color32::from_rgb(0x2e, 0xcc, 0x40))
        );
        assert_eq!(parse_hex("2ecc40"), None);
        assert_eq!(parse_hex("#2ecc4"), None);
        assert_eq!(parse_hex("#ééé"), None);
        assert_eq!(class_color(None, 1), CLASS_FALLBACK[1]);
    }
}
