//! `demo --soak SECONDS`: the demo headless under churn. Every frame spawns and despawns
//! lights and objects through the ECS, every 30 frames the output is resized, and the
//! lighting method and debug view cycle. Once a second it samples the process's resident
//! memory (`/proc/self/statm`), the GPU memory wgpu's allocator reports
//! (`Device::generate_allocator_report`) and the renderer's own target, pool and texture
//! bytes, and the frame time. The curve goes to a CSV; the run fails on a render error
//! or when memory grows faster than the stated slope over the run's second half.

use crate::ecs::{MaterialHandle, MeshHandle, PointLight, RenderOutput, SceneApp, Transform};
use crate::frame::{DebugView, LightingMethod, ViewSettings};
use crate::fuzz::Rng;
use crate::scene::{MaterialId, MeshId, Scene};
use glam::{Quat, Vec3};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the soak does and what it tolerates.
#[derive(Clone, Debug)]
pub struct SoakOptions {
    pub duration: Duration,
    /// Where the per-second samples go (CSV).
    pub csv: PathBuf,
    /// Largest growth of resident memory over the second half, MiB per minute.
    pub max_rss_slope_mib_per_min: f64,
    /// Largest growth of GPU memory (allocator and renderer pools), MiB per minute.
    pub max_gpu_slope_mib_per_min: f64,
    /// For runs too short to fit a slope through the allocator's swings (it moves
    /// between about 28 and 35 MiB over minutes with no leak, BENCHMARKS.md "Soak"):
    /// judge the allocator by how far the second half rises above the first half's
    /// peak, at most this many MiB, instead of by its slope.
    pub max_gpu_rise_mib: Option<f64>,
}

/// One second of the soak.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SoakSample {
    pub t_s: f64,
    pub frames: u64,
    pub rss_mib: f64,
    /// wgpu's allocator: bytes in live allocations (`None`: the backend reports none).
    pub gpu_allocated_mib: Option<f64>,
    /// The renderer's targets, pooled textures and material textures.
    pub renderer_mib: f64,
    pub frame_ms_median: f64,
    pub instances: usize,
    pub lights: usize,
}

/// The curve and its verdict.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SoakReport {
    pub samples: Vec<SoakSample>,
    pub frames: u64,
    pub spawned: u64,
    pub despawned: u64,
    pub resizes: u64,
    /// Least-squares slopes over the second half of the run (after the warm-up cycles),
    /// MiB per minute.
    pub rss_slope_mib_per_min: f64,
    pub gpu_slope_mib_per_min: f64,
    pub renderer_slope_mib_per_min: f64,
    /// Why the run failed, if it did.
    pub failure: Option<String>,
}

/// Resident set size in bytes (Linux; 0 elsewhere).
pub fn rss_bytes() -> u64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/statm") else {
        return 0;
    };
    let pages: u64 = s
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    pages * 4096
}

/// Least-squares slope of `y` over `x`.
pub fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return 0.0;
    }
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (num, den) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    if den > 0.0 { num / den } else { 0.0 }
}

/// The default limits: growth a leak of one small allocation per frame would exceed
/// within minutes, and that allocator noise does not reach.
pub const MAX_RSS_SLOPE_MIB_PER_MIN: f64 = 2.0;
pub const MAX_GPU_SLOPE_MIB_PER_MIN: f64 = 1.0;

/// Frames after which every (size, method, view) combination has been drawn.
pub const WARM_CYCLE: u64 = 240;

const SIZES: [(u32, u32); 4] = [(320, 180), (400, 240), (256, 160), (480, 270)];
const LIVE_LIGHTS: usize = 96;
const LIVE_OBJECTS: usize = 48;

/// Runs the soak on `app` (its output already installed and headless).
pub fn run(app: &mut SceneApp, scene: &Scene, o: &SoakOptions) -> SoakReport {
    let mut rng = Rng::new(0x50A4);
    let mut lights = std::collections::VecDeque::new();
    let mut objects = std::collections::VecDeque::new();
    let (mut spawned, mut despawned, mut resizes) = (0u64, 0u64, 0u64);
    let mut samples = Vec::new();
    let mut frame_ms = Vec::new();
    let mut failure = None;
    let start = Instant::now();
    let mut next_sample = Duration::ZERO;
    let mut frames = 0u64;
    let mut f = || rng.next() as f32 / u64::MAX as f32;
    let meshes = scene.assets.meshes.len().max(1) as u32;
    let materials = scene.assets.materials.len().max(1) as u32;
    let base_settings = app.view_settings();
    while start.elapsed() < o.duration {
        // Churn: a few lights and objects in, the oldest out.
        for _ in 0..3 {
            let p = Vec3::new(f() * 16.0 - 8.0, 0.3 + f() * 2.0, f() * 16.0 - 8.0);
            let e = app.world.spawn((
                Transform::from_translation(p),
                PointLight {
                    color: Vec3::new(f(), f(), f()),
                    intensity: 1.0 + f() * 20.0,
                    range: 1.0 + f() * 6.0,
                    radius: 0.0,
                },
            ));
            lights.push_back(e.id());
            spawned += 1;
        }
        let t = Transform {
            translation: Vec3::new(f() * 12.0 - 6.0, f() * 2.0, f() * 12.0 - 6.0),
            rotation: Quat::from_rotation_y(f() * 6.28),
            scale: Vec3::splat(0.1 + f() * 0.4),
        };
        let e = app.world.spawn((
            t,
            MeshHandle(MeshId((f() * meshes as f32) as u32 % meshes)),
            MaterialHandle(MaterialId((f() * materials as f32) as u32 % materials)),
        ));
        objects.push_back(e.id());
        spawned += 1;
        while lights.len() > LIVE_LIGHTS {
            let e = lights.pop_front().expect("non-empty");
            despawned += app.world.despawn(e) as u64;
        }
        while objects.len() > LIVE_OBJECTS {
            let e = objects.pop_front().expect("non-empty");
            despawned += app.world.despawn(e) as u64;
        }
        if frames % 30 == 0 {
            let (w, h) = SIZES[(frames / 30) as usize % SIZES.len()];
            app.resize(w, h);
            resizes += 1;
        }
        // Every (method, view) pair within 48 frames, so pipelines are warm early.
        let m = LightingMethod::ALL.len() as u64;
        let method = LightingMethod::ALL[(frames % m) as usize];
        let view = DebugView::ALL[((frames / m) % DebugView::ALL.len() as u64) as usize];
        app.set_view_settings(ViewSettings {
            lighting: method,
            debug_view: view,
            ..base_settings
        });
        app.set_time(start.elapsed().as_secs_f32());
        app.update();
        frames += 1;
        let last = app.last_frame();
        if let Some(e) = &last.error {
            failure = Some(format!("frame {frames}: {e}"));
            break;
        }
        let Some(stats) = last.stats.clone() else {
            failure = Some(format!("frame {frames} rendered nothing"));
            break;
        };
        frame_ms.push(stats.wall_ms);
        let elapsed = start.elapsed();
        if elapsed >= next_sample {
            next_sample += Duration::from_secs(1);
            frame_ms.sort_by(f64::total_cmp);
            let median = frame_ms.get(frame_ms.len() / 2).copied().unwrap_or(0.0);
            frame_ms.clear();
            let gpu = match app.output_mut().as_deref() {
                Some(RenderOutput::Headless(r)) => r
                    .renderer
                    .context()
                    .device
                    .generate_allocator_report()
                    .map(|r| r.total_allocated_bytes as f64 / (1 << 20) as f64),
                _ => None,
            };
            let frame = app.frame();
            samples.push(SoakSample {
                t_s: elapsed.as_secs_f64(),
                frames,
                rss_mib: rss_bytes() as f64 / (1 << 20) as f64,
                gpu_allocated_mib: gpu,
                renderer_mib: (stats.target_bytes + stats.pool_bytes + stats.texture_bytes) as f64
                    / (1 << 20) as f64,
                frame_ms_median: median,
                instances: frame.map_or(0, |f| f.instances.len()),
                lights: frame.map_or(0, |f| f.lights.len()),
            });
        }
    }
    let (rss_slope, gpu_slope, renderer_slope, verdict) = judge(&samples, o);
    let failure = failure.or(verdict);
    SoakReport {
        samples,
        frames,
        spawned,
        despawned,
        resizes,
        rss_slope_mib_per_min: rss_slope,
        gpu_slope_mib_per_min: gpu_slope,
        renderer_slope_mib_per_min: renderer_slope,
        failure,
    }
}

/// The memory slopes (resident, GPU allocator, renderer pools; MiB per minute) over
/// the run's second half, and why they fail `o`'s limits, if they do. The window is the
/// second half after every (size, method, view) combination has been drawn twice
/// (pipelines compiled, targets pooled), or the second half alone when that leaves
/// fewer than 8 samples.
pub fn judge(samples: &[SoakSample], o: &SoakOptions) -> (f64, f64, f64, Option<String>) {
    let warm = |s: &&SoakSample| s.frames >= 2 * WARM_CYCLE;
    let mut half: Vec<&SoakSample> = samples
        .iter()
        .skip(samples.len() / 2)
        .filter(warm)
        .collect();
    if half.len() < 8 {
        half = samples.iter().skip(samples.len() / 2).collect();
    }
    let per_min = |get: &dyn Fn(&SoakSample) -> f64| {
        slope(
            &half
                .iter()
                .map(|s| (s.t_s / 60.0, get(s)))
                .collect::<Vec<_>>(),
        )
    };
    let rss = per_min(&|s| s.rss_mib);
    let gpu = per_min(&|s| s.gpu_allocated_mib.unwrap_or(0.0));
    let renderer = per_min(&|s| s.renderer_mib);
    // Short runs: the allocator by its rise over the first half's peak, the pools by
    // their slope; long runs: both by their slopes.
    let peak = |xs: &[&SoakSample]| {
        xs.iter()
            .map(|s| s.gpu_allocated_mib.unwrap_or(0.0))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let first: Vec<&SoakSample> = samples[..samples.len() / 2].iter().collect();
    let rise = peak(&half) - peak(&first);
    let gpu_slope = if o.max_gpu_rise_mib.is_some() {
        renderer
    } else {
        gpu.max(renderer)
    };
    let failure = if rss > o.max_rss_slope_mib_per_min {
        Some(format!(
            "resident memory grows {rss:.2} MiB/min over the second half (limit {})",
            o.max_rss_slope_mib_per_min
        ))
    } else if let Some(limit) = o.max_gpu_rise_mib.filter(|&l| rise > l) {
        Some(format!(
            "GPU allocator rises {rise:.2} MiB above the first half's peak (limit {limit})"
        ))
    } else if gpu_slope > o.max_gpu_slope_mib_per_min {
        Some(format!(
            "GPU memory grows {gpu_slope:.2} MiB/min over the second half (limit {})",
            o.max_gpu_slope_mib_per_min
        ))
    } else {
        None
    };
    (rss, gpu, renderer, failure)
}

/// The samples as CSV, one line per second.
pub fn csv(report: &SoakReport) -> String {
    let mut s = String::from(
        "t_s,frames,rss_mib,gpu_allocated_mib,renderer_mib,frame_ms_median,instances,lights\n",
    );
    for x in &report.samples {
        s += &format!(
            "{:.2},{},{:.2},{},{:.2},{:.2},{},{}\n",
            x.t_s,
            x.frames,
            x.rss_mib,
            x.gpu_allocated_mib
                .map_or(String::new(), |g| format!("{g:.2}")),
            x.renderer_mib,
            x.frame_ms_median,
            x.instances,
            x.lights
        );
    }
    s
}
