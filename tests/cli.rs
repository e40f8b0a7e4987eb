//! The `lamplight` command end to end on the real driver: outputs exist, look like
//! a lit scene, stats carry the promised fields, and bad input fails cleanly.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lamplight"));
    c.env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY");
    c
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamplight-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn asset(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(p)
}

/// Mean and standard deviation of luma in [0, 255].
fn luma_stats(img: &image::RgbaImage) -> (f64, f64) {
    let l: Vec<f64> = img
        .pixels()
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .collect();
    let mean = l.iter().sum::<f64>() / l.len() as f64;
    let var = l.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / l.len() as f64;
    (mean, var.sqrt())
}

#[test]
fn render_writes_a_lit_image_and_stats() {
    let d = scratch("render");
    let (out, stats) = (d.join("a.png"), d.join("s.json"));
    let o = bin()
        .args([
            "render",
            asset("scenes/arena_64.gltf").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--size",
            "320x180",
            "--frames",
            "3",
            "--stats",
            stats.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (320, 180));
    let (mean, sd) = luma_stats(&img);
    assert!(
        mean > 20.0 && mean < 200.0 && sd > 15.0,
        "not a lit scene: mean {mean:.1}, sd {sd:.1}"
    );
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    for key in [
        "adapter",
        "width",
        "height",
        "gbuffer_bytes_per_pixel",
        "passes",
        "frame_ms",
    ] {
        assert!(s.get(key).is_some(), "stats lack `{key}`: {s}");
    }
    assert_eq!(s["gbuffer_bytes_per_pixel"], 14);
    assert!(s["frame_ms"].as_f64().unwrap() > 0.0);
    let passes = s["passes"].as_array().unwrap();
    let names: Vec<&str> = passes.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            // Before the graph: reflection probes' captures (none in this scene).
            "probe_capture",
            "shadows",
            "gbuffer",
            "gbuffer_baked",
            "ssao_gtao",
            "ssao_denoise",
            "ssao_upsample",
            "forward",
            "forward_lists",
            "depth_prepass",
            "multipass_lights",
            "multipass_resolve",
            "lighting",
            "volume_base",
            "volume_lights",
            "volume_resolve",
            "tile_cull",
            "shadow_stencil",
            "tiled_lighting",
            "cluster_assign",
            "clustered_lighting",
            "transparent",
            "nonfinite_count",
            "auto_exposure",
            "tonemap",
            "antialias",
            "debug_view"
        ]
    );
    let pass = |n: &str| passes.iter().find(|p| p["name"] == n).unwrap();
    assert!(
        pass("transparent")["reason"]
            .as_str()
            .is_some_and(|r| r.contains("no visible blended")),
        "{}",
        pass("transparent")
    );
    // `auto` picks clustered for 64 local lights; the other methods' passes say why they did not run.
    assert_eq!(s["method"], "deferred-clustered", "{}", s["method_reason"]);
    assert!(
        pass("clustered_lighting")["ran"].as_bool().unwrap()
            && pass("cluster_assign")["ran"].as_bool().unwrap()
    );
    assert!(
        pass("lighting")["reason"]
            .as_str()
            .unwrap()
            .contains("deferred-clustered")
    );
    // The arena's lights cast no shadows unless asked.
    assert_eq!(pass("shadows")["reason"], "no light casts shadows");
    let debug = pass("debug_view");
    assert_eq!(debug["ran"], false);
    assert!(
        debug["reason"].as_str().unwrap().contains("is lit"),
        "{debug}"
    );
    let (evaluated, useful) = (
        s["light_evaluations"].as_u64().unwrap(),
        s["useful_light_evaluations"].as_u64().unwrap(),
    );
    assert!(useful > 0 && useful <= evaluated, "{useful} of {evaluated}");
    // A static scene re-uploads only the view uniform after its first frame.
    assert!(s["upload_bytes_first_frame"].as_u64().unwrap() > 100_000);
    assert!(
        s["upload_bytes_last_frame"].as_u64().unwrap() <= 512,
        "{}",
        s["upload_bytes_last_frame"]
    );
}

#[test]
fn debug_view_skips_lighting_and_says_why() {
    let d = scratch("view");
    let (out, stats) = (d.join("m.png"), d.join("s.json"));
    let o = bin()
        .args([
            "render",
            asset("scenes/arena_0.gltf").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--size",
            "160x90",
            "--view",
            "material-id",
            "--stats",
            stats.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    let lighting = s["passes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "lighting")
        .unwrap()
        .clone();
    assert_eq!(lighting["ran"], false);
    assert!(
        lighting["reason"].as_str().unwrap().contains("material-id"),
        "{lighting}"
    );
}

#[test]
fn bad_inputs_fail_with_a_named_error_and_write_nothing() {
    let d = scratch("bad");
    let truncated = d.join("truncated.gltf");
    let full = std::fs::read(asset("scenes/arena_64.gltf")).unwrap();
    std::fs::write(&truncated, &full[..full.len() / 2]).unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "render".into(),
                d.join("missing.gltf").display().to_string(),
            ],
            "missing.gltf",
        ),
        (
            vec!["render".into(), truncated.display().to_string()],
            "truncated.gltf",
        ),
        (
            vec![
                "render".into(),
                asset("scenes/arena_0.gltf").display().to_string(),
                "--size".into(),
                "0x10".into(),
            ],
            "outside",
        ),
        (
            vec![
                "render".into(),
                asset("scenes/arena_0.gltf").display().to_string(),
                "--view".into(),
                "sparkles".into(),
            ],
            "unknown view",
        ),
        (
            vec![
                "render".into(),
                asset("scenes/arena_0.gltf").display().to_string(),
                "--frames".into(),
                "0".into(),
            ],
            "--frames",
        ),
        (
            vec![
                "render".into(),
                asset("scenes/arena_0.gltf").display().to_string(),
                "--environment".into(),
                d.join("missing.hdr").display().to_string(),
            ],
            "missing.hdr",
        ),
        (
            vec![
                "reference".into(),
                asset("scenes/arena_0.gltf").display().to_string(),
                "--environment".into(),
                asset("scenes/make_arena.py").display().to_string(),
            ],
            "use .hdr or .exr",
        ),
    ];
    for (args, needle) in cases {
        let out = d.join("never.png");
        let o = bin()
            .args(&args)
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(
            err.contains(needle),
            "{args:?}: stderr does not name `{needle}`: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        assert!(!out.exists(), "{args:?} left an output file");
    }
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "only the truncated input remains: no temporaries"
    );
}

#[test]
fn demo_without_display_renders_headless() {
    let d = scratch("demo");
    let out = d.join("demo.png");
    let o = bin()
        .args([
            "demo",
            "--lights",
            "32",
            "--size",
            "320x180",
            "--frames",
            "2",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("no display"));
    let (mean, sd) = luma_stats(&image::open(&out).unwrap().to_rgba8());
    assert!(
        mean > 15.0 && sd > 10.0,
        "demo frame looks empty: mean {mean:.1}, sd {sd:.1}"
    );
}

#[test]
fn a_broken_shader_override_is_an_error_naming_file_and_line() {
    let dir = scratch("shader-override");
    let file = dir.join("tonemap/tonemap.wgsl");
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    let src = include_str!("../shaders/tonemap/tonemap.wgsl");
    // Line 3 of the override gets a syntax error.
    let mut lines: Vec<&str> = src.lines().collect();
    lines.insert(2, "fn broken( -> {");
    std::fs::write(&file, lines.join("\n")).unwrap();
    let out = dir.join("x.png");
    let o = bin()
        .env("LAMPLIGHT_SHADER_DIR", &dir)
        .arg("render")
        .arg(asset("scenes/arena_0.gltf"))
        .args(["--size", "32x32", "--out"])
        .arg(&out)
        .args(["--method", "forward-naive"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("tonemap/tonemap.wgsl:3"), "{err}");
    assert!(!out.exists());
}

#[test]
fn the_frame_graph_is_written_as_dot() {
    let dir = scratch("graph");
    let dot = dir.join("frame.dot");
    let o = bin()
        .arg("render")
        .arg(asset("scenes/arena_64.gltf"))
        // A fixed exposure: auto exposure would read the HDR target, so no fusion.
        .args(["--size", "64x36", "--exposure", "0", "--out"])
        .arg(dir.join("a.png"))
        .arg("--graph")
        .arg(&dot)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&dot).unwrap();
    assert!(text.starts_with("digraph frame {"), "{text}");
    // Run passes joined by what they hand on; dropped ones with their reasons.
    assert!(
        text.contains(
            "\"gbuffer\" -> \"clustered\" \
             [label=\"gbuffer.albedo\\ngbuffer.normal_material\\ngbuffer.surface\\ngbuffer.depth\"]"
        ),
        "{text}"
    );
    assert!(text.contains("\"clustered\" -> \"output\""), "{text}");
    assert!(
        text.contains("lighting method is deferred-clustered"),
        "{text}"
    );
    assert!(
        text.contains("the lighting pass tonemaps into the"),
        "{text}"
    );
}

/// `scene` without its lights (and, with `keep_camera` false, its cameras), as a
/// self-contained .gltf in `dir`.
fn stripped(scene: &str, dir: &Path, keep_camera: bool) -> PathBuf {
    let mut j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(asset(scene)).unwrap()).unwrap();
    let o = j.as_object_mut().unwrap();
    o.remove("extensions");
    o.remove("extensionsUsed");
    if !keep_camera {
        o.remove("cameras");
    }
    for n in o["nodes"].as_array_mut().unwrap() {
        let n = n.as_object_mut().unwrap();
        n.remove("extensions");
        if !keep_camera {
            n.remove("camera");
        }
    }
    let out = dir.join("stripped.gltf");
    std::fs::write(&out, serde_json::to_vec(&j).unwrap()).unwrap();
    out
}

fn render_stats(scene: &Path, d: &Path, extra: &[&str]) -> (image::RgbaImage, serde_json::Value) {
    let (out, stats) = (d.join("a.png"), d.join("s.json"));
    let o = bin()
        .args([
            "render",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--size",
            "320x180",
            "--stats",
            stats.to_str().unwrap(),
        ])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (
        image::open(&out).unwrap().to_rgba8(),
        serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap(),
    )
}

#[test]
fn a_scene_without_camera_or_lights_gets_the_default_camera_rig_and_auto_exposure() {
    let d = scratch("defaults");
    let scene = stripped("scenes/shadows_spot.gltf", &d, false);
    let (img, s) = render_stats(&scene, &d, &[]);
    lamplight::io::write_png(&d.join("look.png"), &img).unwrap();
    assert_eq!(s["cameras"], serde_json::json!([]));
    assert_eq!(s["default_camera"], true);
    assert_eq!(s["default_lighting"], true);
    assert_eq!(s["lights"], 1, "the default key light");
    assert_eq!(s["exposure"]["mode"], "auto");
    assert!(s["exposure"]["ev100"].as_f64().unwrap().is_finite());
    assert_eq!(s["tonemap"], "aces");
    // The framing shows the whole scene: the background shows around it (at the
    // corners of a three-quarter view) but the scene fills much of the image.
    let bg = *img.get_pixel(0, 0);
    let scene_px: Vec<&image::Rgba<u8>> = img.pixels().filter(|p| **p != bg).collect();
    let covered = scene_px.len() as f64 / (320.0 * 180.0);
    assert!(covered > 0.15 && covered < 0.98, "coverage {covered:.2}");
    let border = (0..320)
        .flat_map(|x| [(x, 0), (x, 179)])
        .chain((0..180).flat_map(|y| [(0, y), (319, y)]))
        .all(|(x, y)| *img.get_pixel(x, y) == bg);
    assert!(border, "the scene is cut off at the image border");
    let luma: Vec<f64> = scene_px
        .iter()
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .collect();
    let mean = luma.iter().sum::<f64>() / luma.len() as f64;
    let (_, sd) = luma_stats(&img);
    assert!(
        mean > 40.0 && mean < 220.0 && sd > 10.0,
        "neither black nor white: scene mean {mean:.1}, image sd {sd:.1}"
    );

    // Without the rig: no lights, only the ambient default, still exposed sensibly.
    let (_, s) = render_stats(&scene, &d, &["--no-default-lights"]);
    assert_eq!(s["default_lighting"], false);
    assert_eq!(s["lights"], 0);
}

#[test]
fn camera_exposure_and_tonemap_flags() {
    let d = scratch("camera-flags");
    let cornell = asset("scenes/cornell_box.gltf");
    // The Cornell box brings an emissive light: no default rig; its one camera.
    let (img, s) = render_stats(&cornell, &d, &["--camera", "0", "--exposure", "-1.5"]);
    assert_eq!(s["cameras"], serde_json::json!(["camera"]));
    assert_eq!(s["camera"], "camera");
    assert_eq!(s["default_lighting"], false);
    assert_eq!(s["exposure"]["mode"], "ev100");
    assert_eq!(s["exposure"]["ev100"], -1.5);
    let (mean, _) = luma_stats(&img);
    assert!(mean > 10.0 && mean < 245.0, "mean {mean}");
    let (_, s) = render_stats(
        &cornell,
        &d,
        &["--camera", "camera", "--tonemap", "pbr-neutral"],
    );
    assert_eq!(s["tonemap"], "pbr-neutral");
    assert_eq!(s["exposure"]["mode"], "auto");

    let o = bin()
        .args(["render", cornell.to_str().unwrap(), "--out"])
        .arg(d.join("x.png"))
        .args(["--camera", "overhead"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("overhead") && err.contains("0: `camera`"),
        "{err}"
    );
    let o = bin()
        .args(["render", cornell.to_str().unwrap(), "--out"])
        .arg(d.join("x.png"))
        .args(["--tonemap", "filmic"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("aces, agx, pbr-neutral, clamp"), "{err}");
}

#[test]
fn gltf_camera_extras_set_the_exposure() {
    let d = scratch("extras");
    let mut j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(asset("scenes/cornell_box.gltf")).unwrap()).unwrap();
    j["cameras"][0]["extras"] = serde_json::json!({"lamplight_exposure": 2.5});
    let scene = d.join("exposed.gltf");
    std::fs::write(&scene, serde_json::to_vec(&j).unwrap()).unwrap();
    let (_, s) = render_stats(&scene, &d, &[]);
    assert_eq!(s["exposure"]["mode"], "ev100");
    assert_eq!(s["exposure"]["ev100"], 2.5);
    // The flag wins over the file.
    let (_, s) = render_stats(&scene, &d, &["--exposure", "auto"]);
    assert_eq!(s["exposure"]["mode"], "auto");
    j["cameras"][0]["extras"] = serde_json::json!({"lamplight_exposure": "bright"});
    std::fs::write(&scene, serde_json::to_vec(&j).unwrap()).unwrap();
    let o = bin()
        .args(["render", scene.to_str().unwrap(), "--out"])
        .arg(d.join("x.png"))
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("`lamplight_exposure` is \"bright\""),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_closed_output_pipe_ends_the_command_without_a_panic() {
    let d = scratch("pipe");
    let (a, b) = (d.join("a.png"), d.join("b.png"));
    image::RgbaImage::from_pixel(64, 64, image::Rgba([40, 80, 120, 255]))
        .save(&a)
        .unwrap();
    image::RgbaImage::from_pixel(64, 64, image::Rgba([42, 80, 120, 255]))
        .save(&b)
        .unwrap();
    for _ in 0..3 {
        let mut child = bin()
            .args(["compare", a.to_str().unwrap(), b.to_str().unwrap()])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // `| head -0`: the reader goes away before the report is written.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{err}");
        assert_ne!(o.status.code(), Some(101), "{err}");
    }
}

/// A machine whose only adapter is OpenGL (here: `WGPU_BACKEND=gl`) gets an error that
/// names the missing Vulkan driver, not a shader-translation failure from the first pass.
#[test]
fn an_opengl_only_machine_is_told_to_install_vulkan() {
    let d = scratch("gl");
    let out = d.join("a.png");
    let o = bin()
        .env("WGPU_BACKEND", "gl")
        .args([
            "render",
            asset("scenes/arena_64.gltf").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--size",
            "64x36",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "rendered through OpenGL: {err}");
    assert!(err.contains("mesa-vulkan-drivers"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists());
}
