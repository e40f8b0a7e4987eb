//! The soak (`demo --soak`): a minute of the arena headless with lights and objects
//! spawned and despawned every frame, resizes, every method and view; no error and no
//! memory growth. The ten-minute run is ignored here (`cargo test --release --test soak
//! -- --ignored`); BENCHMARKS.md has its curve.

use lamplight::ecs::{RenderOutput, SceneApp};
use lamplight::render::{GpuContext, HeadlessRenderer};
use lamplight::scene::{ArenaLayout, arena_scene};
use lamplight::soak::{SoakOptions, SoakSample, judge, slope};
use std::time::Duration;

/// The stated limits for the ten-minute run. A one-minute run is still warming up on
/// lavapipe (resident memory steps up as the driver JIT-compiles and keeps per-frame
/// memory, for several minutes; see BENCHMARKS.md), so it gets looser ones that still
/// catch a leak of a few tens of KiB per frame (the allocator by its rise, see
/// below). 64, not 32: with the SSAO, environment
/// and shadow-atlas variants, one late 26 MiB JIT step inside the 30 s window read as
/// +47 MiB/min on an idle machine (flat before and after it).
fn options(seconds: u64) -> SoakOptions {
    let short = seconds < 300;
    SoakOptions {
        duration: Duration::from_secs(seconds),
        csv: std::env::temp_dir().join("lamplight-soak.csv"),
        max_rss_slope_mib_per_min: if short {
            64.0
        } else {
            lamplight::soak::MAX_RSS_SLOPE_MIB_PER_MIN
        },
        max_gpu_slope_mib_per_min: if short {
            4.0
        } else {
            lamplight::soak::MAX_GPU_SLOPE_MIB_PER_MIN
        },
        // 8 MiB over the ~550 frames of a one-minute run's second half: a leak of
        // 15 KiB a frame. Its slope is no measure: the allocator swings between about 28
        // and 37 MiB over tens of seconds without leaking (BENCHMARKS.md "Soak").
        max_gpu_rise_mib: short.then_some(8.0),
    }
}

fn soak(seconds: u64) {
    let ctx = GpuContext::headless().expect("the soak needs a Vulkan driver");
    let scene = arena_scene(&ArenaLayout {
        lights: 64,
        seed: 1,
    });
    let mut app = SceneApp::new(&scene, 320, 180);
    app.set_output(RenderOutput::Headless(Box::new(HeadlessRenderer::new(
        &ctx,
    ))));
    let r = lamplight::soak::run(&mut app, &scene, &options(seconds));
    eprintln!("{}", lamplight::soak::csv(&r));
    eprintln!(
        "{} frames, RSS {:+.2} MiB/min, GPU {:+.2} MiB/min, pools {:+.2} MiB/min",
        r.frames, r.rss_slope_mib_per_min, r.gpu_slope_mib_per_min, r.renderer_slope_mib_per_min
    );
    assert_eq!(r.failure, None);
    assert!(r.frames >= 100, "only {} frames", r.frames);
    assert!(r.despawned >= 100 && r.resizes >= 3);
    assert!(r.samples.len() as u64 >= seconds - 2);
    assert!(
        r.samples.iter().all(|s| s.gpu_allocated_mib.is_some()),
        "no allocator report"
    );
}

#[test]
fn soak_one_minute_without_errors_or_growth() {
    soak(60);
}

#[test]
#[ignore = "ten minutes; run by hand (BENCHMARKS.md)"]
fn soak_ten_minutes_without_errors_or_growth() {
    soak(600);
}

fn sample(t_s: f64, rss_mib: f64) -> SoakSample {
    SoakSample {
        t_s,
        frames: 1000 + t_s as u64 * 10,
        rss_mib,
        gpu_allocated_mib: Some(30.0),
        renderer_mib: 2.0,
        frame_ms_median: 40.0,
        instances: 300,
        lights: 160,
    }
}

#[test]
fn soak_verdict_catches_a_leak_and_passes_noise() {
    assert!((slope(&[(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]) - 2.0).abs() < 1e-9);
    let o = options(600);
    // 5 MiB/min of growth under +-3 MiB of noise: caught.
    let leak: Vec<SoakSample> = (0..60)
        .map(|t| {
            sample(
                t as f64,
                500.0 + 5.0 * t as f64 / 60.0 + [3.0, -3.0, 0.0][t % 3],
            )
        })
        .collect();
    let (rss, _, _, failure) = judge(&leak, &o);
    assert!((rss - 5.0).abs() < 3.0, "{rss}");
    assert!(failure.is_some_and(|f| f.contains("resident memory")));
    // The same noise on a flat line: passes.
    let flat: Vec<SoakSample> = (0..60)
        .map(|t| sample(t as f64, 500.0 + [3.0, -3.0, 0.0][t % 3]))
        .collect();
    assert_eq!(judge(&flat, &o).3, None);
}

#[test]
fn short_soak_verdict_passes_allocator_swings_and_catches_an_allocator_leak() {
    let o = options(60);
    let with_gpu = |t: usize, mib: f64| SoakSample {
        gpu_allocated_mib: Some(mib),
        ..sample(t as f64, 500.0)
    };
    // Swings of +-4 MiB over 40 s, as the allocator does without a leak: their slope
    // over the second half reads about 13 MiB/min, and the verdict passes.
    let swing: Vec<SoakSample> = (0..60)
        .map(|t| {
            with_gpu(
                t,
                32.0 + 4.0 * (t as f64 * std::f64::consts::TAU / 40.0).sin(),
            )
        })
        .collect();
    assert!(judge(&swing, &o).1.abs() > 4.0, "{}", judge(&swing, &o).1);
    assert_eq!(judge(&swing, &o).3, None);
    // 20 MiB/min of allocator growth under the same swings: caught.
    let leak: Vec<SoakSample> = (0..60)
        .map(|t| {
            with_gpu(
                t,
                swing[t].gpu_allocated_mib.unwrap() + 20.0 * t as f64 / 60.0,
            )
        })
        .collect();
    assert!(
        judge(&leak, &o)
            .3
            .is_some_and(|f| f.contains("GPU allocator rises"))
    );
}
