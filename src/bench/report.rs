//! A bench's results: one row per (scene, config), as CSV and as a markdown table.

use std::fmt::Write as _;
use std::path::PathBuf;

/// Median GPU time of one pass; `None` without timestamp queries.
#[derive(Clone, Debug, PartialEq)]
pub struct PassTime {
    pub name: String,
    pub ms: Option<f64>,
}

/// One (scene, config) measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchRow {
    pub scene: String,
    pub config: String,
    /// The config's knobs, `name=value` pairs.
    pub knobs: String,
    pub width: u32,
    pub height: u32,
    pub warmup: u32,
    pub frames: u32,
    /// Median wall time per frame, encoding to GPU completion.
    pub frame_ms: f64,
    pub frame_ms_min: f64,
    pub frame_ms_max: f64,
    /// Per-pass GPU times of the passes that ran.
    pub passes: Vec<PassTime>,
    /// Exposure both images were tonemapped at for ꟻLIP and PSNR.
    pub exposure: f32,
    pub flip_mean: f64,
    pub flip_p50: f64,
    pub flip_p95: f64,
    pub flip_max: f64,
    /// `f64::INFINITY` when the display images are identical.
    pub psnr_db: f64,
    pub relmse: f64,
    /// On its scene's Pareto front of (frame time, ꟻLIP mean): no other config of the scene is
    /// at least as fast and at least as accurate, and better in one.
    pub pareto: bool,
    /// The lighting method that ran.
    pub method: String,
    /// Pixel × light pairs evaluated, and those inside the light's volume (one extra,
    /// counted frame after the timed ones).
    pub light_evaluations: Option<u64>,
    pub useful_light_evaluations: Option<u64>,
    /// Lights in the frame.
    pub lights: u32,
}

/// Everything a bench run measured, and where it wrote it.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchReport {
    pub name: String,
    pub adapter: String,
    /// Whether the adapter has timestamp queries (per-pass GPU times).
    pub timestamps: bool,
    /// Per scene: where its reference came from.
    pub references: Vec<(String, String)>,
    pub rows: Vec<BenchRow>,
    pub csv: PathBuf,
    pub markdown: PathBuf,
    pub plot: PathBuf,
    /// `scaling.png`, written when the scenes differ in light count.
    pub scaling_plot: Option<PathBuf>,
}

/// Marks each row that no other row of the same scene dominates in (frame time, ꟻLIP mean).
pub fn mark_pareto(rows: &mut [BenchRow]) {
    let flags: Vec<bool> = rows
        .iter()
        .map(|r| {
            !rows.iter().any(|o| {
                o.scene == r.scene
                    && o.frame_ms <= r.frame_ms
                    && o.flip_mean <= r.flip_mean
                    && (o.frame_ms < r.frame_ms || o.flip_mean < r.flip_mean)
            })
        })
        .collect();
    for (r, f) in rows.iter_mut().zip(flags) {
        r.pareto = f;
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// Milliseconds to 0.1 µs.
fn ms(v: f64) -> String {
    format!("{v:.4}")
}

fn num(v: f64) -> String {
    if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v}")
    }
}

impl BenchReport {
    /// Names of the passes timed in any row, in first-seen order.
    pub fn pass_names(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for p in self.rows.iter().flat_map(|r| &r.passes) {
            if !names.contains(&p.name) {
                names.push(p.name.clone());
            }
        }
        names
    }

    fn pass_ms(row: &BenchRow, name: &str) -> Option<f64> {
        row.passes
            .iter()
            .find(|p| p.name == name)
            .and_then(|p| p.ms)
    }

    /// One header line, then one line per row. Times in ms; a pass column is empty where the
    /// adapter had no timestamps; `psnr_db` is `inf` for identical images.
    pub fn to_csv(&self) -> String {
        let passes = self.pass_names();
        let mut header = vec![
            "scene",
            "config",
            "knobs",
            "width",
            "height",
            "warmup",
            "frames",
            "frame_ms_median",
            "frame_ms_min",
            "frame_ms_max",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        header.extend(passes.iter().map(|p| format!("gpu_{p}_ms")));
        header.extend(
            [
                "exposure",
                "flip_mean",
                "flip_p50",
                "flip_p95",
                "flip_max",
                "psnr_db",
                "relmse",
                "pareto",
                "method",
                "light_evaluations",
                "useful_light_evaluations",
                "lights",
            ]
            .map(String::from),
        );
        let mut out = header.join(",") + "\n";
        for r in &self.rows {
            let mut f = vec![
                csv_field(&r.scene),
                csv_field(&r.config),
                csv_field(&r.knobs),
                r.width.to_string(),
                r.height.to_string(),
                r.warmup.to_string(),
                r.frames.to_string(),
                ms(r.frame_ms),
                ms(r.frame_ms_min),
                ms(r.frame_ms_max),
            ];
            f.extend(
                passes
                    .iter()
                    .map(|p| Self::pass_ms(r, p).map(ms).unwrap_or_default()),
            );
            f.extend([
                r.exposure.to_string(),
                num(r.flip_mean),
                num(r.flip_p50),
                num(r.flip_p95),
                num(r.flip_max),
                num(r.psnr_db),
                num(r.relmse),
                r.pareto.to_string(),
                csv_field(&r.method),
                r.light_evaluations
                    .map(|v| v.to_string())
                    .unwrap_or_default(),
                r.useful_light_evaluations
                    .map(|v| v.to_string())
                    .unwrap_or_default(),
                r.lights.to_string(),
            ]);
            out += &(f.join(",") + "\n");
        }
        out
    }

    /// A heading, the conditions, and a table with one row per (scene, config).
    pub fn to_markdown(&self) -> String {
        let passes = self.pass_names();
        let mut s = String::new();
        let first = self.rows.first();
        let _ = writeln!(s, "# Bench `{}`\n", self.name);
        let _ = writeln!(s, "- adapter: {}", self.adapter);
        if let Some(r) = first {
            let _ = writeln!(
                s,
                "- {}x{}, median of {} timed frames after {} warm-up; frame time is wall time from encoding to GPU completion",
                r.width, r.height, r.frames, r.warmup
            );
        }
        let _ = writeln!(
            s,
            "- per-pass GPU times: {}",
            if self.timestamps {
                "timestamp queries"
            } else {
                "not available on this adapter"
            }
        );
        let _ = writeln!(
            s,
            "- error against the reference: FLIP (LDR, display images at the config's exposure; 0 is identical), PSNR (display images; ∞ is identical), relMSE (linear radiance, ε = {})",
            crate::metrics::RELMSE_EPSILON
        );
        for (scene, source) in &self.references {
            let _ = writeln!(s, "- reference `{scene}`: {source}");
        }
        let _ = writeln!(s);
        let mut head = vec!["scene", "config", "knobs", "method", "frame ms"]
            .into_iter()
            .map(String::from)
            .collect::<Vec<_>>();
        head.extend(passes.iter().map(|p| format!("{p} ms")));
        head.extend(
            [
                "light evals (M)",
                "useful",
                "FLIP mean",
                "FLIP p95",
                "PSNR dB",
                "relMSE",
                "Pareto",
            ]
            .map(String::from),
        );
        let _ = writeln!(s, "| {} |", head.join(" | "));
        let align: Vec<&str> = head
            .iter()
            .enumerate()
            .map(|(i, _)| if i < 4 { "---" } else { "---:" })
            .collect();
        let _ = writeln!(s, "|{}|", align.join("|"));
        let cell = |t: &str| t.replace('|', "\\|");
        for r in &self.rows {
            let mut c = vec![
                cell(&r.scene),
                cell(&r.config),
                format!("`{}`", cell(&r.knobs)),
                r.method.clone(),
                format!("{:.3}", r.frame_ms),
            ];
            c.extend(passes.iter().map(|p| {
                Self::pass_ms(r, p)
                    .map(|v| format!("{v:.3}"))
                    .unwrap_or_else(|| "–".into())
            }));
            c.extend([
                r.light_evaluations
                    .map(|v| format!("{:.2}", v as f64 / 1e6))
                    .unwrap_or_else(|| "–".into()),
                match (r.light_evaluations, r.useful_light_evaluations) {
                    (Some(e), Some(u)) if e > 0 => format!("{:.0}%", 100.0 * u as f64 / e as f64),
                    _ => "–".into(),
                },
                format!("{:.4}", r.flip_mean),
                format!("{:.4}", r.flip_p95),
                if r.psnr_db.is_infinite() {
                    "∞".into()
                } else {
                    format!("{:.2}", r.psnr_db)
                },
                format!("{:.3e}", r.relmse),
                if r.pareto { "★" } else { "" }.into(),
            ]);
            let _ = writeln!(s, "| {} |", c.join(" | "));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(scene: &str, config: &str, ms: f64, flip: f64) -> BenchRow {
        BenchRow {
            scene: scene.into(),
            config: config.into(),
            knobs: "a=1, \"b\"".into(),
            width: 4,
            height: 2,
            warmup: 1,
            frames: 10,
            frame_ms: ms,
            frame_ms_min: ms,
            frame_ms_max: ms,
            passes: vec![PassTime {
                name: "lighting".into(),
                ms: None,
            }],
            exposure: 1.0,
            flip_mean: flip,
            flip_p50: flip,
            flip_p95: flip,
            flip_max: flip,
            psnr_db: f64::INFINITY,
            relmse: 0.0,
            pareto: false,
            method: "deferred-naive".into(),
            light_evaluations: Some(10),
            useful_light_evaluations: Some(4),
            lights: 3,
        }
    }

    #[test]
    fn pareto_front_is_per_scene_and_excludes_dominated_points() {
        let mut rows = vec![
            row("a", "fast", 1.0, 0.3),
            row("a", "good", 3.0, 0.1),
            row("a", "bad", 3.5, 0.2),
            row("a", "tie", 3.0, 0.1),
            row("b", "slow-bad", 9.0, 0.9),
        ];
        mark_pareto(&mut rows);
        let on: Vec<_> = rows.iter().map(|r| r.pareto).collect();
        assert_eq!(on, [true, true, false, true, true]);
    }

    #[test]
    fn csv_quotes_fields_and_leaves_missing_pass_times_empty() {
        let report = BenchReport {
            name: "t".into(),
            adapter: "x".into(),
            timestamps: false,
            references: vec![],
            rows: vec![row("a", "c", 1.0, 0.5)],
            csv: PathBuf::new(),
            markdown: PathBuf::new(),
            plot: PathBuf::new(),
            scaling_plot: None,
        };
        let csv = report.to_csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert!(lines[0].contains(",gpu_lighting_ms,"));
        assert!(
            lines[1].starts_with("a,c,\"a=1, \"\"b\"\"\",4,2,1,10,1.0000,1.0000,1.0000,,1,0.5,")
        );
        assert!(lines[1].contains(",inf,0,false"));
        let md = report.to_markdown();
        assert!(md.contains("| a | c |") && md.contains("| ∞ |"), "{md}");
    }
}
