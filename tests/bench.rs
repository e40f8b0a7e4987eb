//! The bench harness on a tiny spec: rows, tables, plot, the reference cache, and bad specs.

mod common;

use lamplight::bench::{self, BenchError, BenchSpec};
use lamplight::frame::FrameData;
use lamplight::hdr::HdrImage;
use lamplight::render::{GpuContext, HeadlessRenderer};
use std::cell::Cell;
use std::path::{Path, PathBuf};

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes")
}

/// A fresh folder under the target's temp dir, kept afterwards for a person to look at.
fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const CONFIGS: &str = r#"
[[config]]
name = "baseline"

[[config]]
name = "no-ambient"
knobs = { ambient = [0.0, 0.0, 0.0] }
"#;

fn tiny_spec(reference: &str) -> String {
    format!(
        "name = \"tiny\"\nsize = \"64x36\"\nwarmup = 1\nframes = 10\n\n[reference]\n{reference}\n\
         [[scene]]\npath = \"arena_64.gltf\"\n\n[[scene]]\npath = \"arena_0.gltf\"\n{CONFIGS}"
    )
}

/// The GPU's own image at default settings: the ground truth of the "baseline" config.
fn gpu_reference(ctx: &GpuContext, frame: &FrameData) -> HdrImage {
    let mut r = HeadlessRenderer::new(ctx);
    r.keep_hdr(true);
    r.render(frame).unwrap();
    r.read_hdr().unwrap()
}

#[test]
fn harness_writes_a_row_per_scene_and_config_and_reuses_its_cached_reference() {
    let ctx = common::gpu();
    let out = out_dir("bench-tiny");
    let spec = BenchSpec::parse(&tiny_spec("samples = 1"), &scenes_dir(), "x").unwrap();
    let calls = Cell::new(0u32);
    let reference = |frame: &FrameData| -> Result<HdrImage, String> {
        calls.set(calls.get() + 1);
        Ok(gpu_reference(&ctx, frame))
    };
    let mut lines = Vec::new();
    let report = bench::run(&ctx, &spec, &out, &reference, &mut |l| {
        lines.push(l.to_owned())
    })
    .unwrap();
    assert_eq!(calls.get(), 2, "one reference per scene");
    assert_eq!(report.rows.len(), 4);
    let progress: Vec<_> = lines.iter().filter(|l| l.starts_with('[')).collect();
    assert_eq!(
        progress.len(),
        4,
        "a progress line per configuration: {lines:?}"
    );

    for r in &report.rows {
        assert!(r.frame_ms > 0.0 && r.frame_ms_min <= r.frame_ms && r.frame_ms <= r.frame_ms_max);
        assert_eq!((r.width, r.height, r.frames), (64, 36, 10));
        if ctx.timestamps {
            assert!(
                r.passes
                    .iter()
                    .any(|p| p.name.ends_with("lighting") && p.ms.is_some())
            );
        }
        if r.config == "baseline" {
            assert_eq!(
                r.flip_mean, 0.0,
                "{}: the reference is this very image",
                r.scene
            );
            assert_eq!(r.psnr_db, f64::INFINITY);
            assert_eq!(r.relmse, 0.0);
            assert!(r.pareto, "zero error is never dominated");
        } else {
            assert!(
                r.flip_mean > 0.0 && r.psnr_db.is_finite() && r.relmse > 0.0,
                "{r:?}"
            );
            assert_eq!(r.knobs, "ambient=[0.0, 0.0, 0.0]");
        }
    }

    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let csv_lines: Vec<&str> = csv.lines().collect();
    assert_eq!(csv_lines.len(), 1 + 4, "{csv}");
    assert!(csv_lines[0].starts_with("scene,config,knobs,"));
    for scene in ["arena_64", "arena_0"] {
        for config in ["baseline", "no-ambient"] {
            let n = csv_lines[1..]
                .iter()
                .filter(|l| l.starts_with(&format!("{scene},{config},")))
                .count();
            assert_eq!(n, 1, "{scene}/{config} in\n{csv}");
        }
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert_eq!(
        md.lines().filter(|l| l.starts_with("| arena")).count(),
        4,
        "{md}"
    );
    assert!(md.contains("| scene | config |"));
    let plot = image::open(out.join("plot.png")).unwrap().to_rgb8();
    assert!(plot.width() >= 800 && plot.height() >= 500);
    assert!(
        plot.pixels().any(|p| p.0 != [255, 255, 255]),
        "plot is blank"
    );
    for f in [
        "images/arena_64--no-ambient.png",
        "heatmaps/arena_0--baseline.flip.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }

    // Other reference settings are another cache entry.
    let spec2 = BenchSpec::parse(&tiny_spec("samples = 2"), &scenes_dir(), "x").unwrap();
    let spec2 = BenchSpec {
        scenes: spec2.scenes[..1].to_vec(),
        configs: spec2.configs[..1].to_vec(),
        ..spec2
    };
    bench::run(&ctx, &spec2, &out, &reference, &mut |_| {}).unwrap();
    assert_eq!(calls.get(), 3);

    // Running the first spec again reuses both of its cached references.
    let again = bench::run(&ctx, &spec, &out, &reference, &mut |_| {}).unwrap();
    assert_eq!(calls.get(), 3, "the cache was not reused");
    assert!(
        again
            .references
            .iter()
            .all(|(_, s)| s.starts_with("cached"))
    );
    assert_eq!(again.rows[0].flip_mean, 0.0);
}

#[test]
fn reference_key_follows_scene_size_and_settings() {
    let scene = scenes_dir().join("arena_64.gltf");
    let t1: toml::Table = toml::from_str("samples = 1").unwrap();
    let t2: toml::Table = toml::from_str("samples = 2").unwrap();
    let k = bench::reference_key(&scene, 64, 36, &t1).unwrap();
    assert_eq!(k, bench::reference_key(&scene, 64, 36, &t1).unwrap());
    assert_eq!(k.len(), 64);
    assert_ne!(k, bench::reference_key(&scene, 64, 37, &t1).unwrap());
    assert_ne!(k, bench::reference_key(&scene, 64, 36, &t2).unwrap());
    let other = scenes_dir().join("arena_0.gltf");
    assert_ne!(k, bench::reference_key(&other, 64, 36, &t1).unwrap());
}

#[test]
fn an_unknown_knob_is_rejected_with_its_name() {
    let text = tiny_spec("").replace(
        "knobs = { ambient = [0.0, 0.0, 0.0] }",
        "knobs = { ssao_radius = 0.5 }",
    );
    let err = BenchSpec::parse(&text, &scenes_dir(), "x").unwrap_err();
    assert!(err.contains("unknown field `ssao_radius`"), "{err}");
    assert!(err.contains("exposure"), "lists the knobs there are: {err}");

    let dir = out_dir("bench-bad-spec");
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let err = BenchSpec::load(&path).unwrap_err();
    assert!(matches!(err, BenchError::Spec { .. }));
    assert!(err.to_string().contains("bad.toml"), "{err}");
}

#[test]
fn a_reference_of_the_wrong_size_is_an_error_naming_the_scene() {
    let ctx = common::gpu();
    let spec = BenchSpec::parse(&tiny_spec(""), &scenes_dir(), "x").unwrap();
    let out = out_dir("bench-wrong-size");
    let reference = |_: &FrameData| Ok(HdrImage::new(32, 18));
    let err = bench::run(&ctx, &spec, &out, &reference, &mut |_| {}).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("`arena_64`") && msg.contains("32x18") && msg.contains("64x36"),
        "{msg}"
    );
    let failing = |_: &FrameData| Err::<HdrImage, _>("out of samples".to_string());
    let msg = bench::run(&ctx, &spec, &out, &failing, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(msg.contains("out of samples"), "{msg}");
}

#[test]
fn bench_command_uses_a_reference_image_from_the_spec() {
    let ctx = common::gpu();
    let dir = out_dir("bench-cli");
    let scene_path = scenes_dir().join("arena_64.gltf");
    let scene = lamplight::scene::load_gltf(&scene_path).unwrap();
    let frame = FrameData::from_scene(&scene, 64, 36, Default::default());
    gpu_reference(&ctx, &frame)
        .save_exr(&dir.join("truth.exr"))
        .unwrap();
    let spec = format!(
        "size = \"64x36\"\nwarmup = 1\nframes = 10\n[[scene]]\npath = {:?}\nreference_image = \"truth.exr\"\n{CONFIGS}",
        scene_path.to_str().unwrap()
    );
    std::fs::write(dir.join("cli.toml"), spec).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lamplight"))
        .arg("bench")
        .arg(dir.join("cli.toml"))
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("[1/2] arena_64 / baseline") && stderr.contains("[2/2]"),
        "{stderr}"
    );
    assert!(stderr.contains("truth.exr"), "{stderr}");
    let csv = std::fs::read_to_string(dir.join("out/results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    // The image is the ground truth itself, so the baseline is exact.
    assert!(csv.contains("arena_64,baseline,defaults,"), "{csv}");
    assert!(dir.join("out/plot.png").is_file());
    assert!(
        !dir.join("out/reference").exists(),
        "a given image is not cached"
    );
}
