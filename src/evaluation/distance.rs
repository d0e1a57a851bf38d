//! Distance thresholds written with a unit (`12`, `12px`, `3.6mm`) and the defaults of DESIGN §4.4.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A distance threshold: full-resolution pixels, or millimetres on the ground.
///
/// Text form: a plain number or one ending in `px` is pixels (`12`, `12px`), one ending in `mm`
/// is millimetres (`3.6mm`); case and spaces around the unit do not matter. The value must be a
/// finite number ≥ 0. [`Display`](fmt::Display) writes the unit (`12px`, `3.6mm`), so the text
/// form round-trips; serde uses the same text.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Distance {
    Px(f64),
    Mm(f64),
}

/// Why a distance could not be read or converted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DistanceError {
    #[error(
        "`{0}` is not a distance: write a number of full-resolution pixels (`12`, `12px`) or of millimetres (`3.6mm`)"
    )]
    Unreadable(String),
    #[error("the distance `{0}` must be a finite number ≥ 0")]
    OutOfRange(String),
    #[error(
        "the distance {0} mm needs a ground sampling distance (mm per px), and the dataset declares none; give it in pixels instead"
    )]
    NeedsGsd(f64),
    #[error("the ground sampling distance must be a finite number of mm per px above 0, got {0}")]
    BadGsd(f64),
}

impl Distance {
    /// The distance in full-resolution pixels. Millimetres need the dataset's ground sampling
    /// distance (mm per full-resolution px); without one, or with one that is not a positive
    /// finite number, this is an error rather than a guess.
    pub fn to_px(self, gsd_mm_per_px: Option<f64>) -> Result<f64, DistanceError> {
        match self {
            Distance::Px(px) => Ok(px),
            Distance::Mm(mm) => {
                let gsd = gsd_mm_per_px.ok_or(DistanceError::NeedsGsd(mm))?;
                if !(gsd.is_finite() && gsd > 0.0) {
                    return Err(DistanceError::BadGsd(gsd));
                }
                Ok(mm / gsd)
            }
        }
    }

    /// The distance in millimetres, where the ground sampling distance allows it.
    pub fn to_mm(self, gsd_mm_per_px: Option<f64>) -> Option<f64> {
        let gsd = valid_gsd(gsd_mm_per_px)?;
        Some(match self {
            Distance::Px(px) => px * gsd,
            Distance::Mm(mm) => mm,
        })
    }
}

impl fmt::Display for Distance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Distance::Px(px) => write!(f, "{px}px"),
            Distance::Mm(mm) => write!(f, "{mm}mm"),
        }
    }
}

impl FromStr for Distance {
    type Err = DistanceError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let trimmed = text.trim();
        let lower = trimmed.to_ascii_lowercase();
        let (number, make): (&str, fn(f64) -> Distance) =
            if let Some(number) = lower.strip_suffix("mm") {
                (number, Distance::Mm)
            } else if let Some(number) = lower.strip_suffix("px") {
                (number, Distance::Px)
            } else {
                (lower.as_str(), Distance::Px)
            };
        let value: f64 = number
            .trim()
            .parse()
            .map_err(|_| DistanceError::Unreadable(trimmed.to_owned()))?;
        if !(value.is_finite() && value >= 0.0) {
            return Err(DistanceError::OutOfRange(trimmed.to_owned()));
        }
        Ok(make(value))
    }
}

impl Serialize for Distance {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Distance {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// The ground sampling distance where it is a positive finite number.
pub(crate) fn valid_gsd(gsd_mm_per_px: Option<f64>) -> Option<f64> {
    gsd_mm_per_px.filter(|g| g.is_finite() && *g > 0.0)
}

/// The PR-curve thresholds of DESIGN §4.4: 3.6, 7.2 and 10.8 mm with a ground sampling distance
/// (the paper's 6, 12, 18 px at 0.6 mm/px), else 12, 24 and 36 full-resolution px.
pub fn default_curve_thresholds(gsd_mm_per_px: Option<f64>) -> Vec<Distance> {
    if valid_gsd(gsd_mm_per_px).is_some() {
        vec![Distance::Mm(3.6), Distance::Mm(7.2), Distance::Mm(10.8)]
    } else {
        vec![Distance::Px(12.0), Distance::Px(24.0), Distance::Px(36.0)]
    }
}

/// The summary-table threshold of DESIGN §4.4 (the paper's Table I): 12 mm with a ground sampling
/// distance, else 40 full-resolution px.
pub fn default_table_threshold(gsd_mm_per_px: Option<f64>) -> Distance {
    if valid_gsd(gsd_mm_per_px).is_some() {
        Distance::Mm(12.0)
    } else {
        Distance::Px(40.0)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.
mod tests {
    use super::*;

    #[test]
    fn parses_units() {
        assert_eq!("12".parse(), Ok(Distance::Px(12.0)));
        assert_eq!("12px".parse(), Ok(Distance::Px(12.0)));
        assert_eq!(" 12 PX ".parse(), Ok(Distance::Px(12.0)));
        assert_eq!("3.6mm".parse(), Ok(Distance::Mm(3.6)));
        assert_eq!("3.6 mm".parse(), Ok(Distance::Mm(3.6)));
        assert_eq!("0".parse(), Ok(Distance::Px(0.0)));
    }

    #[test]
    fn refuses_garbage() {
        for bad in ["", "mm", "px", "12cm", "twelve", "1e", "12pxmm"] {
            assert!(
                matches!(bad.parse::<Distance>(), Err(DistanceError::Unreadable(_))),
                "{bad}"
            );
        }
        for bad in ["-1", "nan", "inf", "-0.5mm", "infmm"] {
            assert!(
                matches!(bad.parse::<Distance>(), Err(DistanceError::OutOfRange(_))),
                "{bad}"
            );
        }
    }

    #[test]
    fn display_round_trips() {
        for d in [Distance::Px(12.0), Distance::Mm(3.6), Distance::Px(0.25)] {
            assert_eq!(d.to_string().parse(), Ok(d));
        }
        assert_eq!(Distance::Px(12.0).to_string(), "12px");
        assert_eq!(Distance::Mm(3.6).to_string(), "3.6mm");
        let json = serde_json::to_string(&Distance::Mm(7.2)).expect("serialize");
        assert_eq!(json, "\"7.2mm\"");
        assert_eq!(
            serde_json::from_str::<Distance>(&json).expect("deserialize"),
            Distance::Mm(7.2)
        );
    }

    #[test]
    fn converts_with_and_without_gsd() {
        assert_eq!(Distance::Px(12.0).to_px(None), Ok(12.0));
        assert_eq!(Distance::Mm(3.0).to_px(Some(0.5)), Ok(6.0));
        assert_eq!(
            Distance::Mm(3.6).to_px(None),
            Err(DistanceError::NeedsGsd(3.6))
        );
        assert_eq!(
            Distance::Mm(3.6).to_px(Some(0.0)),
            Err(DistanceError::BadGsd(0.0))
        );
        assert_eq!(Distance::Px(10.0).to_mm(Some(0.3)), Some(3.0));
        assert_eq!(Distance::Px(10.0).to_mm(None), None);
        let message = Distance::Mm(3.6)
            .to_px(None)
            .expect_err("no gsd")
            .to_string();
        assert!(message.contains("ground sampling distance"), "{message}");
    }

    #[test]
    fn defaults_follow_design() {
        assert_eq!(
            default_curve_thresholds(Some(0.3)),
            vec![Distance::Mm(3.6), Distance::Mm(7.2), Distance::Mm(10.8)]
        );
        assert_eq!(
            default_curve_thresholds(None),
            vec![Distance::Px(12.0), Distance::Px(24.0), Distance::Px(36.0)]
        );
        assert_eq!(default_table_threshold(Some(0.3)), Distance::Mm(12.0));
        assert_eq!(default_table_threshold(None), Distance::Px(40.0));
        assert_eq!(default_table_threshold(Some(f64::NAN)), Distance::Px(40.0));
    }
}
