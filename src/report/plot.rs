//! Drawing a report: PR curves (the paper's Fig. 5) and the summary table (its Table I), as PNG and SVG.

use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::{OVERALL, Report, ReportError, SequenceReport};

/// The font of every plot, shipped in the repository: a bare machine has no system fonts.
const FONT: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));
/// The family the bundled font is registered under; every plot (reports, landmark maps) uses it.
pub(crate) const FAMILY: &str = "sans-serif";

/// One colour per curve threshold, in order (colour-blind-safe, after Okabe and Ito).
const CURVE_COLOURS: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
];

const PANEL_SIZE: (u32, u32) = (440, 400);
const TITLE_HEIGHT: u32 = 44;
const TABLE_ROW_HEIGHT: u32 = 28;
const TABLE_WIDTH: u32 = 860;

/// An image in both formats.
pub struct Drawn {
    pub png: Vec<u8>,
    pub svg: String,
}

/// One panel per sequence (and one for all pooled, when there are several), one curve per curve
/// threshold, precision against recall on 0..1, with a legend giving each curve's AP.
pub(super) fn pr_curves(report: &Report) -> Result<Drawn, ReportError> {
    let panels = panels(report);
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (
        PANEL_SIZE.0 * cols as u32,
        PANEL_SIZE.1 * rows as u32 + TITLE_HEIGHT,
    );
    let picture = Curves {
        title: format!("{}: precision and recall", report.dataset_name),
        panels,
        grid: (rows, cols),
    };
    render(size, "the PR curves", &picture)
}

/// AP, MAD in px and mm and the counts at the table threshold, one row per sequence and one for
/// all pooled.
pub(super) fn table(report: &Report) -> Result<Drawn, ReportError> {
    let rows = report.sequences.len() as u32 + 1;
    let size = (TABLE_WIDTH, TITLE_HEIGHT + TABLE_ROW_HEIGHT * (rows + 1));
    render(size, "the summary table", &Table { report })
}

fn panels(report: &Report) -> Vec<&SequenceReport> {
    let mut panels: Vec<&SequenceReport> = report.sequences.iter().collect();
    if report.sequences.len() > 1 {
        panels.push(&report.overall);
    }
    panels
}

/// Something drawn the same way on any backend.
pub(crate) trait Picture {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String>;
}

struct Curves<'a> {
    title: String,
    panels: Vec<&'a SequenceReport>,
    grid: (usize, usize),
}

impl Picture for Curves<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw_curves(root, &self.title, &self.panels, self.grid)
    }
}

struct Table<'a> {
    report: &'a Report,
}

impl Picture for Table<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw_table(root, self.report)
    }
}

/// Draws the same picture on a bitmap (encoded as PNG) and on an SVG canvas.
fn render(
    size: (u32, u32),
    what: &'static str,
    picture: &impl Picture,
) -> Result<Drawn, ReportError> {
    render_both(size, picture).map_err(|message| ReportError::Plot { what, message })
}

/// Draws `picture` as PNG and SVG with the bundled font; the error says what failed.
pub(crate) fn render_both(size: (u32, u32), picture: &impl Picture) -> Result<Drawn, String> {
    ensure_font()?;
    let mut rgb = vec![255u8; size.0 as usize * size.1 as usize * 3];
    picture.draw(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())?;
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &rgb,
        size.0,
        size.1,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| e.to_string())?;
    let mut svg = String::new();
    picture.draw(SVGBackend::with_string(&mut svg, size).into_drawing_area())?;
    Ok(Drawn { png, svg })
}

/// Registers the bundled font once per process.
fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if registered {
        Ok(())
    } else {
        Err("the bundled font assets/fonts/DejaVuSans.ttf could not be read".to_owned())
    }
}

fn draw_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[&SequenceReport],
    (rows, cols): (usize, usize),
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, (FAMILY, 24)).map_err(e)?;
    for (area, sequence) in root.split_evenly((rows, cols)).iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&sequence.sequence, (FAMILY, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("Recall")
            .y_desc("Precision")
            .x_labels(6)
            .y_labels(6)
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 15))
            .x_label_formatter(&|v| format!("{v:.1}"))
            .y_label_formatter(&|v| format!("{v:.1}"))
            .light_line_style(TRANSPARENT)
            .draw()
            .map_err(e)?;
        for (k, curve) in sequence.curves.iter().enumerate() {
            let colour = CURVE_COLOURS[k % CURVE_COLOURS.len()];
            let points = curve.points.iter().map(|p| (p.recall, p.precision));
            let label = format!(
                "{}: AP {:.3}",
                threshold_label(&curve.summary.threshold),
                curve.summary.ap
            );
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(2)))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
    }
    root.present().map_err(e)
}

fn draw_table<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    report: &Report,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let title = format!(
        "{}: AP and MAD at {}",
        report.dataset_name,
        threshold_label(&report.table_threshold)
    );
    let root = root.titled(&title, (FAMILY, 22)).map_err(e)?;
    let columns: [(&str, i32); 8] = [
        ("Sequence", 20),
        ("AP", 220),
        ("MAD px", 310),
        ("MAD mm", 410),
        ("TP", 510),
        ("FP", 590),
        ("FN", 670),
        ("Merged", 750),
    ];
    let row_height = TABLE_ROW_HEIGHT as i32;
    let text = |s: &str, x: i32, y: i32| Text::new(s.to_owned(), (x, y), (FAMILY, 16).into_font());
    for (name, x) in columns {
        root.draw(&text(name, x, 6)).map_err(e)?;
    }
    let rule = |y: i32| {
        PathElement::new(
            vec![(12, y), (TABLE_WIDTH as i32 - 12, y)],
            RGBColor(90, 90, 90),
        )
    };
    root.draw(&rule(row_height)).map_err(e)?;
    let rows = report
        .sequences
        .iter()
        .chain(std::iter::once(&report.overall));
    for (i, sequence) in rows.enumerate() {
        let y = row_height * (i as i32 + 1) + 6;
        if sequence.sequence == OVERALL && i > 0 {
            root.draw(&rule(y - 4)).map_err(e)?;
        }
        let t = &sequence.table;
        let opt = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{v:.2}"));
        let cells = [
            sequence.sequence.clone(),
            format!("{:.3}", t.ap),
            opt(t.mad_px),
            opt(t.mad_mm),
            t.tp.to_string(),
            t.fp.to_string(),
            t.fn_count.to_string(),
            sequence.merged_count.to_string(),
        ];
        for (cell, (_, x)) in cells.iter().zip(columns) {
            root.draw(&text(cell, x, y)).map_err(e)?;
        }
    }
    root.present().map_err(e)
}

/// `3.6 mm (12 px)` with a ground sampling distance, else `12 px`.
fn threshold_label(threshold: &super::Threshold) -> String {
    let short = |v: f64| {
        let text = format!("{v:.2}");
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    };
    match threshold.mm {
        Some(mm) => format!("{} mm ({} px)", short(mm), short(threshold.px)),
        None => format!("{} px", short(threshold.px)),
    }
}

/// The legend of every plot of the reports: a light box with a grey border.
pub(crate) fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FAMILY, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .draw()
        .map_err(|e| e.to_string())
}
