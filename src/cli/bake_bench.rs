//! `lamplight bake-bench`: the baker's accuracy over bake time and its throughput.
//!
//! 1. A converged bake (`--converged-samples`, cached in OUT by input hash) and a
//!    reference frame by the path tracer (`--reference-spp`, cached likewise).
//! 2. Bakes at rising sample counts, each timed whole (layout, tracing, post), with and
//!    without the denoiser: relMSE of the lightmap texels against the converged bake,
//!    and of the lightmapped frame against the reference.
//! 3. Scaling: time and texel-samples per second as the texel density grows, and as a
//!    tessellated sphere adds triangles.
//!
//! Writes OUT/bake_bench.json and OUT/bake_curve.png and prints Markdown tables.

use super::{CliError, parse_size};
use lamplight::bake::{
    BakeJob, BakeOutput, BakeSettings, Lightmaps, Selection, render_lightmapped,
};
use lamplight::frame::{FrameData, ViewSettings};
use lamplight::hdr::HdrImage;
use lamplight::metrics::relmse;
use lamplight::reference::{Effects, ReferenceSettings, render_reference};
use lamplight::scene::{Material, Scene, SceneInstance};
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct BakeBenchArgs {
    /// A .gltf or .glb file (static/baked flags from its extras, else everything).
    pub scene: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 100.0)]
    pub texels_per_unit: f32,
    #[arg(long, default_value_t = 2)]
    pub bounces: u32,
    /// Samples per texel of the converged bake the curve is measured against.
    #[arg(long, default_value_t = 8192)]
    pub converged_samples: u32,
    /// Samples per pixel of each of the two path-traced reference frames.
    #[arg(long, default_value_t = 2048)]
    pub reference_spp: u32,
    /// Size of the compared frame.
    #[arg(long, default_value = "96x96", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Sample counts of the curve, comma-separated.
    #[arg(long, default_value = "4,8,16,32,64,128,256,512,1024")]
    pub samples: String,
}

#[derive(Serialize)]
struct CurvePoint {
    samples: u32,
    denoise: bool,
    seconds: f64,
    lightmap_relmse: f64,
    frame_relmse: f64,
    texel_samples_per_second: f64,
}

#[derive(Serialize)]
struct ScalePoint {
    kind: &'static str,
    texels_per_unit: f32,
    triangles: u64,
    texels: u64,
    samples: u32,
    seconds: f64,
    texel_samples_per_second: f64,
}

#[derive(Serialize)]
struct Report {
    scene: String,
    threads: usize,
    texels_per_unit: f32,
    bounces: u32,
    texels: u64,
    converged_samples: u32,
    /// Samples per pixel of the reference (two independent halves averaged).
    reference_spp: u32,
    /// The reference's `gi` (diffuse bounces as the path tracer counts them).
    reference_gi: u32,
    /// Seconds the two reference renders took (0 when cached).
    reference_seconds: f64,
    /// Estimated relMSE of the reference itself (its noise): the floor of frame relMSE.
    reference_noise_relmse: f64,
    /// Converged lightmaps' frame against the reference.
    converged_frame_relmse: f64,
    frame: (u32, u32),
    curve: Vec<CurvePoint>,
    scaling: Vec<ScalePoint>,
}

fn invalid(e: impl std::fmt::Display) -> CliError {
    CliError::Invalid(e.to_string())
}

/// Covered texels of every atlas as one row, for relMSE over texels that exist.
fn covered(atlases: &[HdrImage], masks: &[Vec<bool>]) -> HdrImage {
    let pixels: Vec<[f32; 3]> = atlases
        .iter()
        .zip(masks)
        .flat_map(|(img, cov)| {
            img.pixels
                .iter()
                .zip(cov)
                .filter(|(_, c)| **c)
                .map(|(p, _)| *p)
        })
        .collect();
    HdrImage {
        width: pixels.len() as u32,
        height: 1,
        pixels,
    }
}

/// The fastest of up to three runs (one when a run takes over 5 s): the machine is
/// shared, and the minimum is the least disturbed.
fn timed_bake(scene: &Scene, s: &BakeSettings) -> Result<(BakeOutput, f64, u64), CliError> {
    let mut best: Option<(BakeOutput, f64, u64)> = None;
    for _ in 0..3 {
        let start = Instant::now();
        let job = BakeJob::new(scene, s).map_err(invalid)?;
        let raw = job.run(0..job.texel_count(), false);
        let out = job.finish(&raw).map_err(invalid)?;
        let secs = start.elapsed().as_secs_f64();
        let tris = job.triangle_count() as u64;
        if best.as_ref().is_none_or(|b| secs < b.1) {
            best = Some((out, secs, tris));
        }
        if secs > 5.0 {
            break;
        }
    }
    Ok(best.expect("at least one run"))
}

/// Loads `path` if it exists, else makes and saves it.
fn cached(
    path: &Path,
    make: impl FnOnce() -> Result<HdrImage, CliError>,
) -> Result<HdrImage, CliError> {
    if let Ok(img) = HdrImage::load(path) {
        eprintln!("using cached {}", path.display());
        return Ok(img);
    }
    let img = make()?;
    img.save_exr(path).map_err(invalid)?;
    Ok(img)
}

pub fn run(a: BakeBenchArgs) -> Result<(), CliError> {
    let mut scene = lamplight::scene::load_gltf(&a.scene).map_err(|source| CliError::Scene {
        path: a.scene.clone(),
        source,
    })?;
    let all = scene.static_instances.is_empty();
    let sel = if all {
        Selection::All
    } else {
        Selection::Extras
    };
    if scene.baked_lights.is_empty() {
        scene.baked_lights = (0..scene.lights.len()).collect();
    }
    let samples: Vec<u32> = a
        .samples
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<u32>()
                .map_err(|_| invalid(format!("`{s}` in --samples is not a whole number")))
        })
        .collect::<Result<_, _>>()?;
    std::fs::create_dir_all(&a.out).map_err(invalid)?;
    let base = BakeSettings {
        texels_per_unit: a.texels_per_unit,
        bounces: a.bounces,
        statics: sel,
        lights: Selection::Extras,
        ..Default::default()
    };
    let conv_settings = BakeSettings {
        samples: a.converged_samples,
        seed: 0xc0_ffee,
        ..base
    };
    let conv_job = BakeJob::new(&scene, &conv_settings).map_err(invalid)?;
    let texels = conv_job.texel_count() as u64;
    // The converged bake is kept in OUT/converged (re-used while its inputs match).
    eprintln!(
        "converged bake: {texels} texels x {} samples",
        a.converged_samples
    );
    let conv_dir = a.out.join("converged");
    let start = Instant::now();
    lamplight::bake::bake_to_dir(&scene, &conv_settings, &conv_dir, None, true).map_err(invalid)?;
    eprintln!("  {:.1} s", start.elapsed().as_secs_f64());
    let converged_maps = Lightmaps::load(&conv_dir).map_err(invalid)?;
    let converged = covered(&converged_maps.atlases, &conv_job.covered());
    drop(conv_job);

    let view = ViewSettings {
        ambient: glam::Vec3::ZERO,
        ..Default::default()
    };
    let frame = FrameData::from_scene(&scene, a.size.0, a.size.1, view);
    // Two independent references; their mean is the reference, their difference
    // measures its noise (relMSE(a, b) / 4 estimates the mean's own relMSE).
    // The path tracer reaches emissive surfaces only by hitting them, so its first
    // "bounce" is their direct light: with emissive sources only, B baked bounces
    // match gi = B + 1. (Punctual lights are sampled directly: gi = B.)
    let emissive_only = scene.baked_lights.is_empty()
        && scene
            .assets
            .materials
            .iter()
            .any(|m| m.emissive.iter().any(|&c| c > 0.0));
    if !emissive_only && !scene.baked_lights.is_empty() {
        let emissive = scene
            .assets
            .materials
            .iter()
            .any(|m| m.emissive.iter().any(|&c| c > 0.0));
        if emissive {
            eprintln!(
                "warning: emissive surfaces and punctual lights together: the reference's bounce count cannot match the bake's for both"
            );
        }
    }
    let ref_gi = a.bounces + emissive_only as u32;
    let mut refs = Vec::new();
    let mut ref_seconds = 0.0;
    for seed in [7u64, 8] {
        let path = a.out.join(format!(
            "reference-{}x{}-{}spp-gi{}-seed{seed}.exr",
            a.size.0, a.size.1, a.reference_spp, ref_gi
        ));
        let start = Instant::now();
        refs.push(cached(&path, || {
            eprintln!("reference: {} spp, seed {seed}", a.reference_spp);
            render_reference(
                &frame,
                &ReferenceSettings {
                    spp: a.reference_spp,
                    seed,
                    effects: Effects {
                        shadows: true,
                        area_lights: true,
                        indirect_bounces: ref_gi,
                        ..Default::default()
                    },
                    pixel_jitter: false,
                    diffuse_only: true,
                    environment_sampling: true,
                },
                true,
            )
            .map_err(invalid)
        })?);
        ref_seconds += start.elapsed().as_secs_f64();
    }
    let ref_noise = relmse(&refs[0], &refs[1]).map_err(invalid)?.value / 4.0;
    let reference = HdrImage {
        width: refs[0].width,
        height: refs[0].height,
        pixels: refs[0]
            .pixels
            .iter()
            .zip(&refs[1].pixels)
            .map(|(x, y)| std::array::from_fn(|k| 0.5 * (x[k] + y[k])))
            .collect(),
    };
    let conv_frame = render_lightmapped(&scene, &frame, &converged_maps);
    let floor = relmse(&conv_frame, &reference).map_err(invalid)?.value;
    lamplight::io::write_png(
        &a.out.join("frame_converged.png"),
        &conv_frame.to_display(1.0),
    )
    .map_err(invalid)?;
    lamplight::io::write_png(
        &a.out.join("frame_reference.png"),
        &reference.to_display(1.0),
    )
    .map_err(invalid)?;

    let mut curve = Vec::new();
    for &n in &samples {
        for denoise in [false, true] {
            let s = BakeSettings {
                samples: n,
                denoise,
                ..base
            };
            let (out, seconds, _) = timed_bake(&scene, &s)?;
            let lm = relmse(&covered(&out.atlases, &out.covered), &converged)
                .map_err(invalid)?
                .value;
            let img = render_lightmapped(
                &scene,
                &frame,
                &Lightmaps::new(out.manifest.clone(), out.atlases.clone()),
            );
            let fr = relmse(&img, &reference).map_err(invalid)?.value;
            if n == 64 && !denoise {
                lamplight::io::write_png(&a.out.join("frame_64spp.png"), &img.to_display(1.0))
                    .map_err(invalid)?;
            }
            eprintln!(
                "{n:5} samples{}: {seconds:6.2} s, lightmap relMSE {lm:.5}, frame relMSE {fr:.5}",
                if denoise { " +denoise" } else { "" }
            );
            curve.push(CurvePoint {
                samples: n,
                denoise,
                seconds,
                lightmap_relmse: lm,
                frame_relmse: fr,
                texel_samples_per_second: texels as f64 * n as f64 / seconds,
            });
        }
    }

    let mut scaling = Vec::new();
    let scale_samples = 16;
    for f in [0.25f32, 0.5, 1.0, 2.0] {
        let s = BakeSettings {
            samples: scale_samples,
            texels_per_unit: a.texels_per_unit * f,
            ..base
        };
        let (out, seconds, tris) = timed_bake(&scene, &s)?;
        let t = out.manifest.figures.texels;
        scaling.push(ScalePoint {
            kind: "texels",
            texels_per_unit: s.texels_per_unit,
            triangles: tris,
            texels: t,
            samples: scale_samples,
            seconds,
            texel_samples_per_second: (t * scale_samples as u64) as f64 / seconds,
        });
    }
    let bounds = scene.bounds();
    let centre = bounds.min.lerp(bounds.max, 0.5);
    let radius = 0.12 * (bounds.max - bounds.min).min_element();
    for rings in [8u32, 32, 128, 256] {
        let mut s2 = scene.clone();
        let mesh = s2
            .assets
            .add_mesh(lamplight::scene::uv_sphere(rings, 2 * rings));
        let mat = s2.assets.add_material(Material::default());
        let idx = s2.instances.len();
        s2.instances.push(SceneInstance {
            name: "sphere".into(),
            mesh,
            material: mat,
            world: glam::Mat4::from_scale_rotation_translation(
                glam::Vec3::splat(radius),
                glam::Quat::IDENTITY,
                centre + glam::Vec3::new(0.0, 0.0, -radius),
            ),
        });
        s2.static_instances.push(idx);
        let s = BakeSettings {
            samples: scale_samples,
            ..base
        };
        let (out, seconds, tris) = timed_bake(&s2, &s)?;
        let t = out.manifest.figures.texels;
        scaling.push(ScalePoint {
            kind: "triangles",
            texels_per_unit: s.texels_per_unit,
            triangles: tris,
            texels: t,
            samples: scale_samples,
            seconds,
            texel_samples_per_second: (t * scale_samples as u64) as f64 / seconds,
        });
    }

    let report = Report {
        scene: a.scene.display().to_string(),
        threads: rayon::current_num_threads(),
        texels_per_unit: a.texels_per_unit,
        bounces: a.bounces,
        texels,
        converged_samples: a.converged_samples,
        reference_spp: 2 * a.reference_spp,
        reference_gi: ref_gi,
        reference_seconds: ref_seconds,
        reference_noise_relmse: ref_noise,
        converged_frame_relmse: floor,
        frame: a.size,
        curve,
        scaling,
    };
    let json = serde_json::to_vec_pretty(&report).map_err(invalid)?;
    lamplight::io::write_atomic(&a.out.join("bake_bench.json"), &json).map_err(invalid)?;
    let png = plot(&report, floor, ref_noise).map_err(invalid)?;
    lamplight::io::write_atomic(&a.out.join("bake_curve.png"), &png).map_err(invalid)?;

    println!(
        "{}: {} texels at {} texels/unit, {} bounces, {} threads; converged bake {} samples; reference {} spp at {}x{} ({:.0} s); frame relMSE of the converged lightmaps {:.5}, of which the reference's own noise is about {:.5}\n",
        report.scene,
        texels,
        a.texels_per_unit,
        a.bounces,
        report.threads,
        a.converged_samples,
        2 * a.reference_spp,
        a.size.0,
        a.size.1,
        ref_seconds,
        floor,
        ref_noise
    );
    println!(
        "| samples/texel | denoise | bake s | lightmap relMSE vs converged | frame relMSE vs reference | texel-samples/s |"
    );
    println!("|---:|:---:|---:|---:|---:|---:|");
    for p in &report.curve {
        println!(
            "| {} | {} | {:.2} | {:.5} | {:.5} | {:.2} M |",
            p.samples,
            if p.denoise { "yes" } else { "no" },
            p.seconds,
            p.lightmap_relmse,
            p.frame_relmse,
            p.texel_samples_per_second / 1e6
        );
    }
    println!(
        "\n| varied | texels/unit | triangles | texels | samples | bake s | texel-samples/s |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for p in &report.scaling {
        println!(
            "| {} | {} | {} | {} | {} | {:.2} | {:.2} M |",
            p.kind,
            p.texels_per_unit,
            p.triangles,
            p.texels,
            p.samples,
            p.seconds,
            p.texel_samples_per_second / 1e6
        );
    }
    Ok(())
}

fn plot(r: &Report, floor: f64, noise: f64) -> Result<Vec<u8>, String> {
    lamplight::bench::register_plot_font()?;
    let (w, h) = (1000u32, 650u32);
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    {
        let family = lamplight::bench::PLOT_FONT_FAMILY;
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let xs: Vec<f64> = r.curve.iter().map(|p| p.seconds).collect();
        let ys: Vec<f64> = r
            .curve
            .iter()
            .flat_map(|p| [p.lightmap_relmse, p.frame_relmse])
            .chain([floor, noise, 0.01])
            .filter(|v| *v > 0.0)
            .collect();
        let x0 = xs.iter().copied().fold(f64::INFINITY, f64::min).max(1e-3) * 0.8;
        let x1 = xs.iter().copied().fold(0.0, f64::max).max(31.0) * 1.2;
        let y0 = ys.iter().copied().fold(f64::INFINITY, f64::min) * 0.5;
        let y1 = ys.iter().copied().fold(0.0, f64::max) * 2.0;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Lightmap baker, Cornell box: relMSE over bake time ({} threads)",
                    r.threads
                ),
                (family, 24),
            )
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("bake wall time, s")
            .y_desc("relMSE")
            .x_labels(6)
            .x_label_formatter(&|x| format!("{x:.1}"))
            .label_style((family, 16))
            .axis_desc_style((family, 18))
            .draw()
            .map_err(|e| e.to_string())?;
        let series: [(&str, bool, bool, RGBColor); 4] = [
            (
                "lightmap vs converged bake",
                false,
                true,
                RGBColor(31, 119, 180),
            ),
            (
                "lightmap vs converged, denoised",
                true,
                true,
                RGBColor(44, 160, 44),
            ),
            ("frame vs path tracer", false, false, RGBColor(214, 39, 40)),
            (
                "frame vs path tracer, denoised",
                true,
                false,
                RGBColor(255, 127, 14),
            ),
        ];
        for (name, den, lm, colour) in series {
            let pts: Vec<(f64, f64)> = r
                .curve
                .iter()
                .filter(|p| p.denoise == den)
                .map(|p| {
                    (
                        p.seconds,
                        if lm {
                            p.lightmap_relmse
                        } else {
                            p.frame_relmse
                        },
                    )
                })
                .filter(|p| p.1 > 0.0)
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 4, colour.filled())))
                .map_err(|e| e.to_string())?;
        }
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(LineSeries::new(
                vec![(x0, 0.01), (x1, 0.01)],
                grey.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label("1% target")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
        chart
            .draw_series(LineSeries::new(
                vec![(30.0, y0), (30.0, y1)],
                grey.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
        let black = RGBColor(0, 0, 0);
        if floor > 0.0 {
            chart
                .draw_series(LineSeries::new(
                    vec![(x0, floor), (x1, floor)],
                    black.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?
                .label("converged lightmaps vs path tracer")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], black));
        }
        let dashed = RGBColor(150, 60, 150);
        if noise > 0.0 {
            chart
                .draw_series(LineSeries::new(
                    vec![(x0, noise), (x1, noise)],
                    dashed.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?
                .label("path tracer's own noise (estimated)")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], dashed));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font((family, 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    let img = image::RgbImage::from_raw(w, h, rgb).ok_or("plot buffer")?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| e.to_string())?;
    Ok(png)
}
