//! `plot.png`: frame time against ꟻLIP error, a point per (scene, config) labelled with the
//! config's name in its scene's colour; each scene's Pareto front is drawn as a line through
//! its filled points, dominated configs are hollow. The legend has its own panel on the right
//! and labels are placed where they overlap no other label or point.
//!
//! Text uses DejaVu Sans shipped in `assets/fonts/` (Bitstream Vera licence, beside it), compiled
//! in: no system font lookup, so the plot looks the same on every machine.

use super::report::{BenchReport, BenchRow};
use plotters::prelude::*;
use plotters::style::FontStyle;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
/// Font family name the bundled plot font is registered under.
pub const FAMILY: &str = "sans-serif";
pub const WIDTH: u32 = 1200;
pub const HEIGHT: u32 = 800;
const LEGEND_WIDTH: u32 = 250;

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

/// Registers the bundled DejaVu Sans for plotters (once).
pub fn register_font() -> Result<(), String> {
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
    render_png("plot", |rgb| draw(report, rgb))
}

/// Draws a WIDTH × HEIGHT chart with the bundled font and encodes it as PNG.
fn render_png(
    what: &str,
    draw: impl FnOnce(&mut [u8]) -> Result<(), Box<dyn std::error::Error>>,
) -> Result<Vec<u8>, String> {
    register_font()?;
    let mut rgb = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    draw(&mut rgb).map_err(|e| format!("cannot draw the {what}: {e}"))?;
    let img = image::RgbImage::from_raw(WIDTH, HEIGHT, rgb).expect("buffer fits");
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| format!("cannot encode the {what}: {e}"))?;
    Ok(png)
}

/// The distinct values of a row field, in first-seen order.
fn distinct<'a>(rows: &'a [BenchRow], field: impl Fn(&'a BenchRow) -> &'a str) -> Vec<&'a str> {
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        let v = field(r);
        if !names.contains(&v) {
            names.push(v);
        }
    }
    names
}

fn scenes(rows: &[BenchRow]) -> Vec<&str> {
    distinct(rows, |r| &r.scene)
}

/// A pixel rectangle, for label placement.
#[derive(Clone, Debug)]
struct Rect {
    x: i32,
    y: i32,
    w: i32,
    h: i32,
}

impl Rect {
    fn new(x: i32, y: i32, w: i32, h: i32) -> Rect {
        Rect { x, y, w, h }
    }

    fn overlaps(&self, o: &Rect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }
}

fn draw(report: &BenchReport, rgb: &mut [u8]) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(rgb, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, footer) = root.split_vertically(HEIGHT - 34);
    let (main, legend) = top.split_horizontally(WIDTH - LEGEND_WIDTH);
    let rows = &report.rows;
    let x_max = rows.iter().map(|r| r.frame_ms).fold(0.0, f64::max);
    let y_max = rows.iter().map(|r| r.flip_mean).fold(0.0, f64::max);
    let x_max = if x_max > 0.0 { x_max * 1.2 } else { 1.0 };
    let y_max = if y_max > 0.0 { y_max * 1.2 } else { 0.01 };
    // The y axis starts a little below zero so exact (zero-error) points show whole.

    let mut chart = ChartBuilder::on(&main)
        .caption(
            format!("{}: frame time against error", report.name),
            (FAMILY, 30),
        )
        .margin(24)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..x_max, -0.03 * y_max..y_max)?;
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
        chart.draw_series(LineSeries::new(front, colour.stroke_width(3)))?;
        chart.draw_series(points.iter().map(|r| {
            let style = if r.pareto {
                colour.filled()
            } else {
                colour.stroke_width(2)
            };
            Circle::new((r.frame_ms, r.flip_mean), 7, style)
        }))?;
    }

    // Labels last, in their scene's colour, each placed beside its point where it overlaps no
    // other label or point.
    let scene_names = scenes(rows);
    let colour_of = |scene: &str| {
        let i = scene_names.iter().position(|s| *s == scene).unwrap_or(0);
        COLOURS[i % COLOURS.len()]
    };
    let font = (FAMILY, 18).into_font().color(&BLACK);
    let (px_x, px_y) = chart.plotting_area().get_pixel_range();
    let centres: Vec<(i32, i32)> = rows
        .iter()
        .map(|r| chart.backend_coord(&(r.frame_ms, r.flip_mean)))
        .collect();
    let mut taken: Vec<Rect> = centres
        .iter()
        .map(|&(x, y)| Rect::new(x - 8, y - 8, 16, 16))
        .collect();
    for (r, &(x, y)) in rows.iter().zip(&centres) {
        let (w, h) = main.estimate_text_size(&r.config, &font)?;
        let (w, h) = (w as i32, h as i32);
        let candidates = [
            (x + 10, y - h - 6),
            (x + 10, y + 6),
            (x - w - 10, y - h - 6),
            (x - w - 10, y + 6),
            (x - w / 2, y - h - 12),
            (x - w / 2, y + 12),
            (x + 12, y - h / 2),
            (x - w - 12, y - h / 2),
            (x + 10, y - 2 * h - 10),
            (x - w - 10, y - 2 * h - 10),
        ];
        let inside = |c: &Rect| {
            c.x >= px_x.start && c.x + c.w <= px_x.end && c.y >= px_y.start && c.y + c.h <= px_y.end
        };
        let fits = |c: &Rect| inside(c) && !taken.iter().any(|t| t.overlaps(c));
        let rects = candidates.map(|(cx, cy)| Rect::new(cx, cy, w, h));
        let spot = rects
            .iter()
            .find(|c| fits(c))
            .or_else(|| rects.iter().find(|c| inside(c)))
            .unwrap_or(&rects[0])
            .clone();
        let colour = colour_of(&r.scene);
        let style = font.clone().color(&colour);
        main.draw(&Text::new(r.config.clone(), (spot.x, spot.y), style))?;
        taken.push(spot);
    }

    // The legend, in its own panel so it never hides a point.
    let text = |t: &str, x: i32, y: i32, size: u32, colour: RGBColor| {
        legend.draw(&Text::new(
            t.to_owned(),
            (x, y),
            (FAMILY, size).into_font().color(&colour),
        ))
    };
    let mut y = 90;
    text("scenes", 16, y, 20, BLACK)?;
    for (i, scene) in scenes(rows).into_iter().enumerate() {
        y += 30;
        let colour = COLOURS[i % COLOURS.len()];
        legend.draw(&PathElement::new(
            [(16, y + 10), (48, y + 10)],
            colour.stroke_width(3),
        ))?;
        legend.draw(&Circle::new((32, y + 10), 6, colour.filled()))?;
        text(scene, 58, y, 18, BLACK)?;
    }
    let grey = RGBColor(90, 90, 90);
    y += 50;
    legend.draw(&Circle::new((24, y + 9), 6, grey.filled()))?;
    text("on the Pareto front", 40, y, 16, grey)?;
    y += 24;
    legend.draw(&Circle::new((24, y + 9), 6, grey.stroke_width(2)))?;
    text("dominated: another config", 40, y, 16, grey)?;
    text("is as fast and as exact", 40, y + 20, 16, grey)?;
    y += 48;
    legend.draw(&PathElement::new(
        [(12, y + 9), (36, y + 9)],
        grey.stroke_width(3),
    ))?;
    text("the scene's front", 40, y, 16, grey)?;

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

/// `scaling.png`: median frame time (left) and light evaluations (right) against the
/// scene's light count, log scales, a line per config. `None` when the rows do not span
/// at least two light counts.
pub fn scaling_png(report: &BenchReport) -> Option<Result<Vec<u8>, String>> {
    let mut counts: Vec<u32> = report.rows.iter().map(|r| r.lights).collect();
    counts.sort_unstable();
    counts.dedup();
    if counts.len() < 2 {
        return None;
    }
    Some(render_png("scaling plot", |rgb| {
        draw_scaling(report, &counts, rgb)
    }))
}

fn configs(rows: &[BenchRow]) -> Vec<&str> {
    distinct(rows, |r| &r.config)
}

fn draw_scaling(
    report: &BenchReport,
    counts: &[u32],
    rgb: &mut [u8],
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(rgb, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, footer) = root.split_vertically(HEIGHT - 34);
    let (charts, legend) = top.split_horizontally(WIDTH - LEGEND_WIDTH);
    let panels = charts.split_evenly((1, 2));
    let rows = &report.rows;
    let names = configs(rows);
    // Light counts sit evenly spaced at their index; the axis labels name them.
    let x_of = |lights: u32| counts.iter().position(|&c| c == lights).unwrap_or(0) as f64;
    let label = |x: &f64| {
        counts
            .get(x.round() as usize)
            .filter(|_| (x - x.round()).abs() < 1e-6)
            .map(|c| c.to_string())
            .unwrap_or_default()
    };
    let x_range = -0.3..(counts.len() as f64 - 0.7);
    type Value = fn(&BenchRow) -> Option<f64>;
    let series: [(&str, &str, Value); 2] = [
        ("frame time", "median frame time, ms", |r| Some(r.frame_ms)),
        ("light evaluations", "pixel x light pairs evaluated", |r| {
            r.light_evaluations.filter(|&e| e > 0).map(|e| e as f64)
        }),
    ];
    for (panel, (title, y_desc, value)) in panels.iter().zip(series) {
        let values: Vec<f64> = rows.iter().filter_map(value).collect();
        if values.is_empty() {
            continue;
        }
        let lo = values.iter().copied().fold(f64::MAX, f64::min) * 0.7;
        let hi = values.iter().copied().fold(0.0, f64::max) * 1.4;
        let mut chart = ChartBuilder::on(panel)
            .caption(title, (FAMILY, 24))
            .margin(16)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(x_range.clone(), (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("lights in the scene")
            .y_desc(y_desc)
            .x_labels(counts.len() * 4)
            .x_label_formatter(&label)
            .y_labels(12)
            .y_label_formatter(&|v| {
                if *v >= 1e6 {
                    format!("{}M", v / 1e6)
                } else {
                    format!("{v}")
                }
            })
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (i, name) in names.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let mut points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.config == *name)
                .filter_map(|r| value(r).map(|v| (x_of(r.lights), v)))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart.draw_series(LineSeries::new(points.clone(), colour.stroke_width(3)))?;
            chart.draw_series(
                points
                    .into_iter()
                    .map(|p| Circle::new(p, 5, colour.filled())),
            )?;
        }
    }
    let mut y = 90;
    legend.draw(&Text::new(
        "configs".to_owned(),
        (16, y),
        (FAMILY, 20).into_font().color(&BLACK),
    ))?;
    for (i, name) in names.iter().enumerate() {
        y += 30;
        let colour = COLOURS[i % COLOURS.len()];
        legend.draw(&PathElement::new(
            [(16, y + 10), (48, y + 10)],
            colour.stroke_width(3),
        ))?;
        legend.draw(&Text::new(
            name.to_string(),
            (58, y),
            (FAMILY, 18).into_font().color(&BLACK),
        ))?;
    }
    let (w, h) = rows.first().map(|r| (r.width, r.height)).unwrap_or((0, 0));
    footer.draw_text(
        &format!(
            "{}: {w}x{h}, {}; evaluations from one counted frame",
            report.name, report.adapter
        ),
        &(FAMILY, 16).into_font().color(&RGBColor(90, 90, 90)),
        (24, 6),
    )?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::report::BenchRow;

    fn row(config: &str, lights: u32, ms: f64) -> BenchRow {
        BenchRow {
            scene: format!("arena_{lights}"),
            config: config.into(),
            knobs: String::new(),
            width: 64,
            height: 36,
            warmup: 1,
            frames: 10,
            frame_ms: ms,
            frame_ms_min: ms,
            frame_ms_max: ms,
            passes: vec![],
            exposure: 1.0,
            flip_mean: 0.0,
            flip_p50: 0.0,
            flip_p95: 0.0,
            flip_max: 0.0,
            psnr_db: f64::INFINITY,
            relmse: 0.0,
            pareto: false,
            method: config.into(),
            light_evaluations: Some(lights as u64 * 1000),
            useful_light_evaluations: Some(lights as u64 * 500),
            lights,
        }
    }

    fn report(rows: Vec<BenchRow>) -> BenchReport {
        BenchReport {
            name: "t".into(),
            adapter: "a".into(),
            timestamps: false,
            references: vec![],
            rows,
            csv: Default::default(),
            markdown: Default::default(),
            plot: Default::default(),
            scaling_plot: None,
        }
    }

    #[test]
    fn scaling_plot_needs_two_light_counts_and_draws_each_config() {
        assert!(scaling_png(&report(vec![row("a", 64, 1.0), row("b", 64, 2.0)])).is_none());
        let rows = [0, 64, 256]
            .into_iter()
            .flat_map(|n| [row("naive", n, 10.0 + n as f64), row("tiled", n, 5.0)])
            .collect();
        let png = scaling_png(&report(rows)).unwrap().unwrap();
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
        // Both configs' colours appear (their lines), not just axes and text.
        for c in &COLOURS[..2] {
            let n = img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count();
            assert!(n > 100, "colour {c:?}: {n} pixels");
        }
    }
}
