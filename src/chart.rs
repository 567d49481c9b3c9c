//! The speed-against-accuracy chart of `isocast accuracy`, drawn with `plotters`: three panels
//! sharing the speed axis (Mrays/s), with the worst scene's p99 depth error, missed plus false
//! hit fraction, and p99 normal error on logarithmic axes. One point per method, coloured by
//! refine method; methods on the Pareto front are filled, the others hollow. PNG or SVG by the
//! file's extension. The font is compiled in (DejaVu Sans, its licence beside it), so drawing
//! needs no system fonts.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::accuracy::Summary;
use crate::error::{Error, Result};

static FONT: &[u8] = include_bytes!("chart/DejaVuSans.ttf");

/// Values below these floors are drawn at the floor (a log axis has no zero).
const DEPTH_FLOOR: f64 = 1e-7;
const HIT_FLOOR: f64 = 1e-5;
const NORMAL_FLOOR: f64 = 1e-3;

pub fn draw(path: &Path, summary: &[Summary], title: &str) -> Result<()> {
    let fail = |e: String| Error::Usage(format!("{}: cannot draw the chart: {e}", path.display()));
    // Registering twice is harmless; the font is valid by construction.
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| fail("the compiled-in font did not load".into()))?;
    let size = (1500, 520);
    let svg = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    let res = if svg {
        draw_on(
            SVGBackend::new(path, size).into_drawing_area(),
            summary,
            title,
        )
    } else {
        draw_on(
            BitMapBackend::new(path, size).into_drawing_area(),
            summary,
            title,
        )
    };
    res.map_err(fail)
}

/// One colour per refine method, dark enough for labels on white.
const COLOURS: [RGBColor; 8] = [
    RGBColor(200, 30, 30),
    RGBColor(30, 140, 40),
    RGBColor(210, 120, 0),
    RGBColor(30, 80, 200),
    RGBColor(170, 40, 170),
    RGBColor(0, 0, 0),
    RGBColor(0, 150, 150),
    RGBColor(120, 80, 30),
];

type Metric = (&'static str, fn(&Summary) -> f64, f64);

fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    summary: &[Summary],
    title: &str,
) -> std::result::Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(e)?;
    let panels = root.split_evenly((1, 3));
    let metrics: [Metric; 3] = [
        ("p99 depth error (voxels)", |s| s.depth_p99, DEPTH_FLOOR),
        (
            "missed + false hits (fraction; bottom = none)",
            |s| s.missed_fraction + s.false_fraction,
            HIT_FLOOR,
        ),
        (
            "p99 normal error (degrees)",
            |s| s.normal_p99_deg,
            NORMAL_FLOOR,
        ),
    ];
    let xmax = summary
        .iter()
        .map(|s| s.mrays_per_s)
        .fold(0.0, f64::max)
        .max(1e-3)
        * 1.25;
    let mut refines: Vec<&str> = vec![];
    for s in summary {
        if !refines.contains(&s.refine.as_str()) {
            refines.push(&s.refine);
        }
    }
    for (p, (panel, (name, value, floor))) in panels.iter().zip(metrics).enumerate() {
        let v = |s: &Summary| value(s).max(floor);
        let ymax = summary.iter().map(v).fold(floor, f64::max) * 3.0;
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 17))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..xmax, (floor * 0.5..ymax).log_scale())
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("Mrays/s (all scenes)")
            .y_label_formatter(&|y| format!("{y:.0e}"))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        for (k, refine) in refines.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let pts: Vec<&Summary> = summary.iter().filter(|s| s.refine == *refine).collect();
            chart
                .draw_series(pts.iter().map(|s| {
                    let style = if s.pareto {
                        colour.filled()
                    } else {
                        colour.stroke_width(2)
                    };
                    Circle::new((s.mrays_per_s, v(s)), 5, style)
                }))
                .map_err(e)?
                .label(*refine)
                .legend(move |(x, y)| Circle::new((x, y), 5, colour.filled()));
            chart
                .draw_series(pts.iter().map(|s| {
                    // The refine method is the colour; the normal method is named only when it
                    // is not the default gradient.
                    let rest = s.method.strip_prefix(*refine).unwrap_or(&s.method);
                    let label = rest.replace(" gradient", "");
                    let label = format!(" {}", label.trim());
                    Text::new(
                        label,
                        (s.mrays_per_s, v(s)),
                        ("sans-serif", 11).into_font().color(&BLACK),
                    )
                }))
                .map_err(e)?;
        }
        if p + 1 < panels.len() {
            continue;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .border_style(BLACK)
            .background_style(WHITE.mix(0.85))
            .label_font(("sans-serif", 12))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
