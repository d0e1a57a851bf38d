//! Plots of a map comparison, as PNG and SVG: both maps with their matches and outliers (laid
//! out like the paper's Fig. 7) and the cumulative distribution of match distances (its Fig. 8).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::compare::Comparison;
use super::map::LandmarkMap;
pub use crate::report::plot::Drawn;
use crate::report::plot::{FAMILY, Picture, legend, render_both as render};

// Okabe–Ito: A blue, B orange, matches green, outliers vermilion.
const A_COLOUR: RGBColor = RGBColor(0, 114, 178);
const B_COLOUR: RGBColor = RGBColor(230, 159, 0);
const MATCH_COLOUR: RGBColor = RGBColor(0, 158, 115);
const OUTLIER_COLOUR: RGBColor = RGBColor(213, 94, 0);

/// Both maps over each other: A circles, B crosses, matches joined, outliers ringed.
pub fn maps_plot(a: &LandmarkMap, b: &LandmarkMap, c: &Comparison) -> Result<Drawn, String> {
    let points = a
        .landmarks
        .iter()
        .chain(&b.landmarks)
        .map(|l| (l.x_m, l.y_m));
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(0.1);
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    // Roughly equal scales on both axes, within a sensible picture.
    let width = 1600u32;
    let plot_h = ((f64::from(width) - 120.0) * (y1 - y0) / (x1 - x0)).clamp(260.0, 1000.0);
    let size = (width, plot_h as u32 + 140);
    let title = format!(
        "{} ({}) vs {} ({}): {} matches, {} + {} outliers within {:.0} mm",
        a.sequence,
        a.source.kind,
        b.sequence,
        b.source.kind,
        c.matches.len(),
        c.outliers_a.len(),
        c.outliers_b.len(),
        c.match_radius_m * 1e3
    );
    render(
        size,
        &MapsPicture {
            a,
            b,
            c,
            title,
            range: (x0, x1, y0, y1),
        },
    )
}

struct MapsPicture<'a> {
    a: &'a LandmarkMap,
    b: &'a LandmarkMap,
    c: &'a Comparison,
    title: String,
    range: (f64, f64, f64, f64),
}

impl Picture for MapsPicture<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        let (a, b, c, title) = (self.a, self.b, self.c, &self.title);
        let (x0, x1, y0, y1) = self.range;
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FAMILY, 20))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 15))
            .light_line_style(TRANSPARENT)
            .draw()
            .map_err(e)?;
        chart
            .draw_series(c.matches.iter().map(|m| {
                PathElement::new(
                    vec![(m.a_m[0], m.a_m[1]), (m.b_m[0], m.b_m[1])],
                    MATCH_COLOUR.stroke_width(2),
                )
            }))
            .map_err(e)?;
        chart
            .draw_series(
                a.landmarks
                    .iter()
                    .map(|l| Circle::new((l.x_m, l.y_m), 4, A_COLOUR.stroke_width(2))),
            )
            .map_err(e)?
            .label(format!(
                "A: {} ({} landmarks)",
                a.sequence,
                a.landmarks.len()
            ))
            .legend(|(x, y)| Circle::new((x + 8, y), 4, A_COLOUR.stroke_width(2)));
        chart
            .draw_series(
                b.landmarks
                    .iter()
                    .map(|l| Cross::new((l.x_m, l.y_m), 4, B_COLOUR.stroke_width(2))),
            )
            .map_err(e)?
            .label(format!(
                "B: {} ({} landmarks)",
                b.sequence,
                b.landmarks.len()
            ))
            .legend(|(x, y)| Cross::new((x + 8, y), 4, B_COLOUR.stroke_width(2)));
        chart
            .draw_series(
                c.outliers_a.iter().chain(&c.outliers_b).map(|o| {
                    Circle::new((o.at_m[0], o.at_m[1]), 9, OUTLIER_COLOUR.stroke_width(2))
                }),
            )
            .map_err(e)?
            .label("outlier")
            .legend(|(x, y)| Circle::new((x + 8, y), 6, OUTLIER_COLOUR.stroke_width(2)));
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        root.present().map_err(e)
    }
}

/// The fraction of matches within each distance, 0 to the match radius.
pub fn cdf_plot(label: &str, c: &Comparison) -> Result<Drawn, String> {
    let cdf = c.cdf();
    let radius_mm = c.match_radius_m * 1e3;
    let title = format!(
        "{label}: match distances (mean {:.2} mm, {} matches)",
        c.errors.distance_mm.mean,
        c.matches.len()
    );
    render(
        (900, 540),
        &CdfPicture {
            cdf,
            radius_mm,
            title,
        },
    )
}

struct CdfPicture {
    cdf: Vec<(f64, f64)>,
    radius_mm: f64,
    title: String,
}

impl Picture for CdfPicture {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        let (cdf, radius_mm) = (&self.cdf, self.radius_mm);
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, (FAMILY, 18))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..radius_mm.max(1.0), 0.0..1.0)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("Distance error (mm)")
            .y_desc("Fraction of matches")
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 15))
            .light_line_style(TRANSPARENT)
            .draw()
            .map_err(e)?;
        let mut steps = vec![(0.0, 0.0)];
        let mut previous = 0.0;
        for &(d, f) in cdf {
            steps.push((d, previous));
            steps.push((d, f));
            previous = f;
        }
        steps.push((radius_mm, previous));
        chart
            .draw_series(LineSeries::new(steps, A_COLOUR.stroke_width(2)))
            .map_err(e)?;
        root.present().map_err(e)
    }
}
