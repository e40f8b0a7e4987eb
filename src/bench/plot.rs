//! `plot.png`: frame time against ꟻLIP error, a point per (scene, config), each scene's Pareto
//! front drawn as a line through its filled points.
//!
//! Text uses DejaVu Sans shipped in `assets/fonts/` (Bitstream Vera licence, beside it), compiled
//! in: no system font lookup, so the plot looks the same on every machine.

use super::report::{BenchReport, BenchRow};
use plotters::prelude::*;
use plotters::style::FontStyle;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";
pub const WIDTH: u32 = 1200;
pub const HEIGHT: u32 = 800;

/// Tableau 10: distinct on white, none too pale.
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn register_font() -> Result<(), String> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err("the bundled plot font could not be read".into())
    }
}

/// The plot as PNG bytes.
pub fn plot_png(report: &BenchReport) -> Result<Vec<u8>, String> {
    register_font()?;
    let mut rgb = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    draw(report, &mut rgb).map_err(|e| format!("cannot draw the plot: {e}"))?;
    let img = image::RgbImage::from_raw(WIDTH, HEIGHT, rgb).expect("buffer fits");
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| format!("cannot encode the plot: {e}"))?;
    Ok(png)
}

fn scenes(rows: &[BenchRow]) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if !names.contains(&r.scene.as_str()) {
            names.push(&r.scene);
        }
    }
    names
}

fn draw(report: &BenchReport, rgb: &mut [u8]) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(rgb, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let (main, footer) = root.split_vertically(HEIGHT - 34);
    let rows = &report.rows;
    let x_max = rows.iter().map(|r| r.frame_ms).fold(0.0, f64::max);
    let y_max = rows.iter().map(|r| r.flip_mean).fold(0.0, f64::max);
    let x_max = if x_max > 0.0 { x_max * 1.2 } else { 1.0 };
    let y_max = if y_max > 0.0 { y_max * 1.2 } else { 0.01 };

    let mut chart = ChartBuilder::on(&main)
        .caption(
            format!("{}: frame time against error", report.name),
            (FAMILY, 30),
        )
        .margin(24)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)?;
    chart
        .configure_mesh()
        .x_desc("median frame time, ms (to GPU completion)")
        .y_desc("mean FLIP error against the reference")
        .label_style((FAMILY, 18))
        .axis_desc_style((FAMILY, 20))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;

    for (i, scene) in scenes(rows).into_iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let points: Vec<&BenchRow> = rows.iter().filter(|r| r.scene == scene).collect();
        let mut front: Vec<(f64, f64)> = points
            .iter()
            .filter(|r| r.pareto)
            .map(|r| (r.frame_ms, r.flip_mean))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(front, colour.stroke_width(3)))?
            .label(format!("{scene}: Pareto front"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], colour.stroke_width(3)));
        chart
            .draw_series(points.iter().map(|r| {
                let style = if r.pareto {
                    colour.filled()
                } else {
                    colour.stroke_width(2)
                };
                Circle::new((r.frame_ms, r.flip_mean), 7, style)
            }))?
            .label(format!("{scene}: config (filled: on the front)"))
            .legend(move |(x, y)| Circle::new((x + 12, y), 6, colour.stroke_width(2)));
        chart.draw_series(points.iter().map(|r| {
            EmptyElement::at((r.frame_ms, r.flip_mean))
                + Text::new(
                    r.config.clone(),
                    (10, -22),
                    (FAMILY, 18).into_font().color(&BLACK),
                )
        }))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font((FAMILY, 18))
        .draw()?;

    let (w, h) = rows.first().map(|r| (r.width, r.height)).unwrap_or((0, 0));
    let frames = rows.first().map(|r| r.frames).unwrap_or(0);
    footer.draw_text(
        &format!(
            "{w}x{h}, median of {frames} frames, {}; FLIP on display images (LDR-FLIP)",
            report.adapter
        ),
        &(FAMILY, 16).into_font().color(&RGBColor(90, 90, 90)),
        (24, 6),
    )?;
    root.present()?;
    Ok(())
}
