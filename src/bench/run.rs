//! Running a bench: per scene a reference (cached), per configuration a timing and an error.

use super::report::{self, BenchReport, BenchRow, PassTime};
use super::spec::{BenchSpec, SceneSpec};
use crate::frame::{FrameData, ViewSettings};
use crate::hdr::HdrImage;
use crate::metrics::{self, MetricError};
use crate::render::{FrameStats, GpuContext, GpuError, HeadlessRenderer};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The ground truth for a frame: the CPU reference renderer, wrapped by its caller with the
/// spec's `[reference]` settings. It is called once per scene whose reference is not cached,
/// with the frame at [`ViewSettings::default`] (no knobs applied), and must return an image of
/// the frame's size.
pub type ReferenceFn<'a> = dyn Fn(&FrameData) -> Result<HdrImage, String> + 'a;

/// Why a bench could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("bench spec {}: {reason}", path.display())]
    Spec { path: PathBuf, reason: String },
    #[error("cannot load scene {}", path.display())]
    Scene {
        path: PathBuf,
        source: crate::scene::SceneError,
    },
    #[error("reference for scene `{scene}`: {reason}")]
    Reference { scene: String, reason: String },
    #[error("scene `{scene}`, config `{config}`: cannot compare with the reference")]
    Metric {
        scene: String,
        config: String,
        source: MetricError,
    },
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error("{0}")]
    Invalid(String),
    #[error("cannot write {}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

fn write_err(path: &Path) -> impl FnOnce(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Write {
        path: path.to_owned(),
        source,
    }
}

/// A name made safe for a file name.
pub(crate) fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Bumped whenever what a cached reference depends on changes in a way the key does not see.
const REFERENCE_KEY_VERSION: &str = "lamplight bench reference v1";

/// Hex SHA-256 over the scene's bytes (with external buffers and images of a glTF), the size,
/// the view settings of the reference frame and the `[reference]` table.
pub fn reference_key(
    scene_path: &Path,
    width: u32,
    height: u32,
    reference: &toml::Table,
) -> std::io::Result<String> {
    let bytes = std::fs::read(scene_path)?;
    let mut h = Sha256::new();
    let mut field = |name: &str, data: &[u8]| {
        h.update(name.as_bytes());
        h.update((data.len() as u64).to_le_bytes());
        h.update(data);
    };
    field("version", REFERENCE_KEY_VERSION.as_bytes());
    field("scene", &bytes);
    let dir = scene_path.parent().unwrap_or(Path::new(""));
    for uri in external_uris(&bytes) {
        // A missing file changes the key too (and the scene fails to load anyway).
        let data = std::fs::read(dir.join(percent_decode(&uri))).unwrap_or_default();
        field(&format!("uri {uri}"), &data);
    }
    field("size", format!("{width}x{height}").as_bytes());
    field("view", format!("{:?}", ViewSettings::default()).as_bytes());
    field(
        "reference",
        toml::to_string(reference)
            .expect("a table serialises")
            .as_bytes(),
    );
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Relative URIs of a glTF's buffers and images (not `data:` ones).
fn external_uris(bytes: &[u8]) -> Vec<String> {
    let Ok(doc) = gltf::Gltf::from_slice_without_validation(bytes) else {
        return Vec::new();
    };
    let buffers = doc.buffers().filter_map(|b| match b.source() {
        gltf::buffer::Source::Uri(u) => Some(u.to_owned()),
        gltf::buffer::Source::Bin => None,
    });
    let images = doc.images().filter_map(|i| match i.source() {
        gltf::image::Source::Uri { uri, .. } => Some(uri.to_owned()),
        gltf::image::Source::View { .. } => None,
    });
    buffers
        .chain(images)
        .filter(|u| !u.starts_with("data:"))
        .collect()
}

/// `%XX` escapes decoded, as the importer resolves URIs.
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = b
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match (b[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(v)) => {
                out.push(v);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The scene's ground truth and where it came from.
fn reference_for(
    spec: &BenchSpec,
    scene: &SceneSpec,
    frame: &FrameData,
    out_dir: &Path,
    reference: &ReferenceFn,
    progress: &mut dyn FnMut(&str),
) -> Result<(HdrImage, String), BenchError> {
    let err = |reason: String| BenchError::Reference {
        scene: scene.name.clone(),
        reason,
    };
    let size_ok = |img: &HdrImage| {
        if (img.width, img.height) == (spec.width, spec.height) {
            Ok(())
        } else {
            Err(err(format!(
                "the reference is {}x{} but the bench renders {}x{}",
                img.width, img.height, spec.width, spec.height
            )))
        }
    };
    if let Some(path) = &scene.reference_image {
        let img = HdrImage::load(path).map_err(|e| err(e.to_string()))?;
        size_ok(&img)?;
        progress(&format!(
            "reference {}: image {}",
            scene.name,
            path.display()
        ));
        return Ok((img, format!("image {}", path.display())));
    }
    let key = reference_key(&scene.path, spec.width, spec.height, &spec.reference)
        .map_err(|e| err(format!("cannot read {}: {e}", scene.path.display())))?;
    let cached = out_dir.join("reference").join(format!(
        "{}-{}x{}-{}.exr",
        file_safe(&scene.name),
        spec.width,
        spec.height,
        &key[..16]
    ));
    if let Ok(img) = HdrImage::load(&cached)
        && (img.width, img.height) == (spec.width, spec.height)
    {
        progress(&format!(
            "reference {}: cached {}",
            scene.name,
            cached.display()
        ));
        return Ok((img, format!("cached {}", cached.display())));
    }
    progress(&format!("reference {}: rendering", scene.name));
    let start = std::time::Instant::now();
    let img = reference(frame).map_err(err)?;
    size_ok(&img)?;
    metrics::check(&img, &img).map_err(|e| err(e.to_string()))?;
    img.save_exr(&cached).map_err(|e| err(e.to_string()))?;
    progress(&format!(
        "reference {}: rendered in {:.1} s -> {}",
        scene.name,
        start.elapsed().as_secs_f64(),
        cached.display()
    ));
    Ok((img, format!("rendered {}", cached.display())))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Renders `frame` `warmup + frames` times and summarises the timed frames.
/// Median, min and max frame time, and per-pass medians.
type Timing = (f64, f64, f64, Vec<PassTime>);

/// Times every `(renderer, frame)` pair interleaved: after each one's warm-up, round
/// after round renders one frame of each in turn, so that a shared machine whose speed
/// drifts during the bench slows every configuration alike and their ratios hold. Each
/// round starts one configuration later than the one before, so every configuration
/// takes every place in the order equally often: on lavapipe the frame right after
/// another configuration's is measurably slower than the one after that.
fn time_interleaved(
    renderers: &mut [HeadlessRenderer],
    frames: &[FrameData],
    warmup: u32,
    rounds: u32,
) -> Result<Vec<Timing>, BenchError> {
    for (r, f) in renderers.iter_mut().zip(frames) {
        for _ in 0..warmup {
            r.render(f)?;
        }
    }
    let n = frames.len();
    let mut timed: Vec<Vec<FrameStats>> = vec![Vec::new(); n];
    for round in 0..rounds as usize {
        for k in 0..n {
            let c = (round + k) % n;
            timed[c].push(renderers[c].render(&frames[c])?);
        }
    }
    Ok(timed.iter().map(|t| summarise(t)).collect())
}

fn summarise(timed: &[FrameStats]) -> Timing {
    let wall: Vec<f64> = timed.iter().map(|s| s.wall_ms).collect();
    let last = timed.last().expect("frames >= 1");
    let passes = last
        .passes
        .iter()
        .filter(|p| p.ran)
        .map(|p| {
            let ms: Vec<f64> = timed
                .iter()
                .filter_map(|s| s.pass(p.name).and_then(|q| q.ms))
                .collect();
            PassTime {
                name: p.name.to_owned(),
                ms: (!ms.is_empty()).then(|| median(ms)),
            }
        })
        .collect();
    let min = wall.iter().copied().fold(f64::INFINITY, f64::min);
    let max = wall.iter().copied().fold(0.0, f64::max);
    (median(wall), min, max, passes)
}

/// Runs every (scene, config) of `spec` and writes `results.csv`, `results.md`, `plot.png`,
/// and per configuration its display image and ꟻLIP heatmap, under `out_dir`.
///
/// Each configuration gets a fresh renderer; its frame is the scene's at
/// [`ViewSettings::default`] with the configuration's knobs applied. Times are wall times from
/// encoding to GPU completion (median over `frames` after `warmup`; a scene's configurations
/// take their frames in turn, see [`time_interleaved`]), per-pass GPU times come
/// from timestamp queries where the adapter has them. Errors are against the scene's
/// reference, at the configuration's exposure.
pub fn run(
    ctx: &GpuContext,
    spec: &BenchSpec,
    out_dir: &Path,
    reference: &ReferenceFn,
    progress: &mut dyn FnMut(&str),
) -> Result<BenchReport, BenchError> {
    let max = ctx.device.limits().max_texture_dimension_2d;
    if spec.width > max || spec.height > max {
        return Err(BenchError::Invalid(format!(
            "size {}x{} exceeds this adapter's maximum texture dimension {max}",
            spec.width, spec.height
        )));
    }
    let total = spec.scenes.len() * spec.configs.len();
    let mut rows = Vec::with_capacity(total);
    let mut references = Vec::new();
    for scene_spec in &spec.scenes {
        let scene =
            crate::scene::load_gltf(&scene_spec.path).map_err(|source| BenchError::Scene {
                path: scene_spec.path.clone(),
                source,
            })?;
        for w in &scene.warnings {
            progress(&format!("warning: {}: {w}", scene_spec.name));
        }
        let base = FrameData::from_scene(&scene, spec.width, spec.height, ViewSettings::default());
        let (truth, source) = reference_for(spec, scene_spec, &base, out_dir, reference, progress)?;
        references.push((scene_spec.name.clone(), source));
        let frames: Vec<FrameData> = spec
            .configs
            .iter()
            .map(|config| {
                let mut frame = base.clone();
                config.knobs.apply(&mut frame);
                frame
            })
            .collect();
        let mut renderers: Vec<HeadlessRenderer> =
            frames.iter().map(|_| HeadlessRenderer::new(ctx)).collect();
        progress(&format!(
            "{}: timing {} config(s) in turn, {} warm-up + {} timed frames each",
            scene_spec.name,
            frames.len(),
            spec.warmup,
            spec.frames
        ));
        let timings = time_interleaved(&mut renderers, &frames, spec.warmup, spec.frames)?;
        for (((config, frame), renderer), timing) in spec
            .configs
            .iter()
            .zip(frames)
            .zip(&mut renderers)
            .zip(timings)
        {
            let (frame_ms, frame_ms_min, frame_ms_max, passes) = timing;
            // One more frame, with the light counters on and the HDR radiance kept for
            // the error metrics (timed frames go without either).
            let mut counted = frame.clone();
            counted.view.settings.count_light_evaluations = true;
            renderer.keep_hdr(true);
            let counts = renderer.render(&counted)?;
            let hdr = renderer.read_hdr()?;
            // Auto exposure meters the reference, as `lamplight reference` does.
            let exposure = frame.view.settings.exposure.multiplier_for(&truth);
            let m = metrics::all(&hdr, &truth, exposure).map_err(|source| BenchError::Metric {
                scene: scene_spec.name.clone(),
                config: config.name.clone(),
                source,
            })?;
            let stem = format!(
                "{}--{}",
                file_safe(&scene_spec.name),
                file_safe(&config.name)
            );
            let image_path = out_dir.join("images").join(format!("{stem}.png"));
            crate::io::write_png(&image_path, &hdr.to_display(exposure))
                .map_err(write_err(&image_path))?;
            let heat_path = out_dir.join("heatmaps").join(format!("{stem}.flip.png"));
            metrics::heatmap_png(&m.flip.error_map, &heat_path).map_err(write_err(&heat_path))?;
            let row = BenchRow {
                scene: scene_spec.name.clone(),
                config: config.name.clone(),
                knobs: config.knobs.describe(),
                width: spec.width,
                height: spec.height,
                warmup: spec.warmup,
                frames: spec.frames,
                frame_ms,
                frame_ms_min,
                frame_ms_max,
                passes,
                exposure,
                flip_mean: m.flip.mean,
                flip_p50: m.flip.p50,
                flip_p95: m.flip.p95,
                flip_max: m.flip.max,
                psnr_db: m.psnr.db,
                relmse: m.relmse.value,
                pareto: false,
                method: counts.method.to_string(),
                light_evaluations: counts.light_evaluations,
                useful_light_evaluations: counts.useful_light_evaluations,
                lights: counts.lights,
            };
            progress(&format!(
                "[{}/{total}] {} / {}: {:.3} ms, FLIP {:.4} (p95 {:.4}), PSNR {:.2} dB, relMSE {:.3e}",
                rows.len() + 1,
                row.scene,
                row.config,
                row.frame_ms,
                row.flip_mean,
                row.flip_p95,
                row.psnr_db,
                row.relmse
            ));
            rows.push(row);
        }
    }
    report::mark_pareto(&mut rows);
    let report = BenchReport {
        name: spec.name.clone(),
        adapter: ctx.adapter_name(),
        timestamps: ctx.timestamps,
        references,
        rows,
        csv: out_dir.join("results.csv"),
        markdown: out_dir.join("results.md"),
        plot: out_dir.join("plot.png"),
        scaling_plot: None,
    };
    crate::io::write_atomic(&report.csv, report.to_csv().as_bytes())
        .map_err(write_err(&report.csv))?;
    crate::io::write_atomic(&report.markdown, report.to_markdown().as_bytes())
        .map_err(write_err(&report.markdown))?;
    let png = super::plot::plot_png(&report).map_err(BenchError::Invalid)?;
    crate::io::write_atomic(&report.plot, &png).map_err(write_err(&report.plot))?;
    let mut report = report;
    if let Some(png) = super::plot::scaling_png(&report) {
        let path = out_dir.join("scaling.png");
        crate::io::write_atomic(&path, &png.map_err(BenchError::Invalid)?)
            .map_err(write_err(&path))?;
        report.scaling_plot = Some(path);
    }
    Ok(report)
}
