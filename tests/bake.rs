//! The lightmap baker against closed forms and the reference path tracer, and its
//! contracts: up-to-date detection, atomic output, tiles that merge into the single
//! bake, thread-count determinism, typed errors for bad input.

mod common;

use common::{add, plane, save_image, sphere, two_boxes, unit_box};
use glam::{Mat4, Quat, Vec2, Vec3};
use lamplight::bake::{
    BakeError, BakeReport, BakeSettings, Lightmaps, Selection, Tile, bake, bake_to_dir,
    is_up_to_date, merge_dir, render_lightmapped,
};
use lamplight::frame::{FrameData, ViewSettings};
use lamplight::hdr::HdrImage;
use lamplight::metrics::relmse;
use lamplight::reference::{Effects, ReferenceSettings, render_reference};
use lamplight::scene::{LightKind, Material, MeshData, Scene, SceneLight};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamplight-bake-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn all() -> BakeSettings {
    BakeSettings {
        statics: Selection::All,
        lights: Selection::All,
        ..Default::default()
    }
}

/// A 2 x 2 plane under a point light of `intensity` cd at height `h`.
fn lit_plane(intensity: f32, h: f32) -> Scene {
    let mut s = Scene::default();
    add(&mut s, plane(1.0), Material::default(), Mat4::IDENTITY);
    s.lights.push(SceneLight {
        name: "bulb".into(),
        kind: LightKind::Point {
            color: Vec3::ONE,
            intensity,
            range: 1000.0,
            radius: 0.0,
        },
        world: Mat4::from_translation(Vec3::new(0.3, h, -0.2)),
    });
    s
}

/// Lightmap irradiance at points of instance 0's triangles, and the points.
fn sample_points(scene: &Scene, maps: &Lightmaps, n: usize) -> Vec<(Vec3, Vec3)> {
    let mesh = &scene.assets.meshes[scene.instances[0].mesh.0 as usize];
    let world = scene.instances[0].world;
    let tris = mesh.indices.len() / 3;
    let mut out = Vec::new();
    for k in 0..n {
        let p = (k % tris) as u32;
        let (u, v) = (
            ((k * 37) % 101) as f32 / 101.0,
            ((k * 61) % 103) as f32 / 103.0,
        );
        let (b1, b2) = if u + v > 1.0 {
            (1.0 - u, 1.0 - v)
        } else {
            (u, v)
        };
        let idx = &mesh.indices[3 * p as usize..3 * p as usize + 3];
        let c = idx.iter().map(|&i| Vec3::from(mesh.positions[i as usize]));
        let c: Vec<Vec3> = c.collect();
        let pos = world.transform_point3(c[0] * (1.0 - b1 - b2) + c[1] * b1 + c[2] * b2);
        let e = maps.irradiance(scene, 0, p, b1, b2).unwrap();
        out.push((pos, e));
    }
    out
}

fn as_image(v: &[Vec3]) -> HdrImage {
    HdrImage {
        width: v.len() as u32,
        height: 1,
        pixels: v.iter().map(|p| p.to_array()).collect(),
    }
}

#[test]
fn point_light_over_a_plane_gives_the_analytic_irradiance() {
    let (intensity, h) = (5.0, 1.0);
    let scene = lit_plane(intensity, h);
    let settings = BakeSettings {
        texels_per_unit: 16.0,
        samples: 1,
        bounces: 0,
        ..all()
    };
    let out = bake(&scene, &settings, false).unwrap();
    let maps = Lightmaps::new(out.manifest.clone(), out.atlases.clone());
    let light = Vec3::new(0.3, h, -0.2);
    let pts = sample_points(&scene, &maps, 2000);
    let analytic: Vec<Vec3> = pts
        .iter()
        .map(|(p, _)| {
            let d = light - *p;
            Vec3::splat(intensity * (d.y / d.length()) / d.length_squared())
        })
        .collect();
    let baked: Vec<Vec3> = pts.iter().map(|x| x.1).collect();
    let err = relmse(&as_image(&baked), &as_image(&analytic))
        .unwrap()
        .value;
    assert!(err < 1e-3, "relMSE {err}");
    // Not black: the brightest point is the closed form's peak, within a texel's change.
    let peak = baked.iter().map(|e| e.x).fold(0.0, f32::max);
    assert!(peak > 0.9 * intensity / (h * h), "peak {peak}");
    // The comparator fails on a wrong lightmap: 10% too bright, or black.
    let bright: Vec<Vec3> = baked.iter().map(|e| *e * 1.1).collect();
    assert!(
        relmse(&as_image(&bright), &as_image(&analytic))
            .unwrap()
            .value
            > 5e-3
    );
    let black = vec![Vec3::ZERO; baked.len()];
    assert!(
        relmse(&as_image(&black), &as_image(&analytic))
            .unwrap()
            .value
            > 0.5
    );
    let img = &out.atlases[0];
    save_image(
        "bake_point_plane",
        &img.to_display(1.0 / std::f32::consts::PI),
    );
}

#[test]
fn directional_light_shows_no_acne_at_any_scale() {
    for scale in [1e-3f32, 1.0, 1e3] {
        let mut s = Scene::default();
        let world = Mat4::from_scale_rotation_translation(
            Vec3::splat(scale),
            Quat::from_rotation_x(0.3) * Quat::from_rotation_z(0.2),
            Vec3::new(0.37, 0.1, -0.2) * scale,
        );
        add(&mut s, unit_box(), Material::default(), world);
        let dir = Vec3::new(0.2, -1.0, 0.1).normalize();
        s.lights.push(SceneLight {
            name: "sun".into(),
            kind: LightKind::Directional {
                color: Vec3::ONE,
                illuminance: 3.0,
            },
            world: Mat4::from_quat(Quat::from_rotation_arc(Vec3::NEG_Z, dir)),
        });
        let settings = BakeSettings {
            texels_per_unit: 12.0 / scale,
            samples: 1,
            bounces: 0,
            ..all()
        };
        let out = bake(&s, &settings, false).unwrap();
        let maps = Lightmaps::new(out.manifest.clone(), out.atlases.clone());
        // Every sampled point of a lit face gets exactly E = illuminance * cos.
        let mesh = &s.assets.meshes[0];
        let (mut lit, mut bad) = (0, 0);
        for p in 0..mesh.indices.len() / 3 {
            let n = world
                .transform_vector3(Vec3::from(mesh.normals[mesh.indices[3 * p] as usize]))
                .normalize();
            let cos = n.dot(-dir);
            if cos < 0.05 {
                continue;
            }
            let grid = (1..6).flat_map(|i| (1..6).map(move |j| (i, j)));
            for (b1, b2) in grid
                .filter(|(i, j)| i + j < 7)
                .map(|(i, j)| (i as f32 / 7.0, j as f32 / 7.0))
            {
                let e = maps.irradiance(&s, 0, p as u32, b1, b2).unwrap().x;
                lit += 1;
                if (e - 3.0 * cos).abs() > 0.02 * 3.0 * cos {
                    bad += 1;
                }
            }
        }
        assert!(lit > 20);
        assert_eq!(bad, 0, "scale {scale}: {bad} of {lit} lit points wrong");
    }
}

#[test]
fn bake_dir_is_up_to_date_atomic_and_replaces_old_atlases() {
    let dir = tmp("uptodate");
    let scene = lit_plane(5.0, 1.0);
    let s = BakeSettings {
        texels_per_unit: 8.0,
        samples: 2,
        bounces: 1,
        ..all()
    };
    let (r, _) = bake_to_dir(&scene, &s, &dir, None, false).unwrap();
    let BakeReport::Written { atlases, .. } = r else {
        panic!("first bake must write: {r:?}")
    };
    let first = std::fs::read(&atlases[0]).unwrap();
    let (r, _) = bake_to_dir(&scene, &s, &dir, None, false).unwrap();
    assert!(matches!(r, BakeReport::UpToDate { .. }), "{r:?}");
    // Different settings: a new bake, and the old atlas file is gone.
    let s2 = BakeSettings { seed: 9, ..s };
    let (r, _) = bake_to_dir(&scene, &s2, &dir, None, false).unwrap();
    let BakeReport::Written { atlases: a2, .. } = r else {
        panic!("changed seed must re-bake")
    };
    assert_ne!(a2[0], atlases[0]);
    assert!(!atlases[0].exists());
    let files: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(files.len(), 2, "manifest + one atlas, no temporaries");
    // An interrupted bake (new atlases written, manifest not yet replaced) leaves the
    // previous bake loadable and still up to date.
    let out3 = bake(&scene, &BakeSettings { seed: 10, ..s }, false).unwrap();
    out3.atlases[0]
        .save_exr(&dir.join(&out3.manifest.atlases[0].file))
        .unwrap();
    let maps = Lightmaps::load(&dir).unwrap();
    assert_eq!(maps.manifest.settings.seed, 9);
    let (r, _) = bake_to_dir(&scene, &s2, &dir, None, false).unwrap();
    assert!(matches!(r, BakeReport::UpToDate { .. }));
    // A damaged atlas is not up to date and is rebaked.
    std::fs::write(&a2[0], b"garbage").unwrap();
    let hash = maps.manifest.input_hash.clone();
    assert!(!is_up_to_date(&dir, &hash));
    assert!(Lightmaps::load(&dir).is_err());
    let (r, _) = bake_to_dir(&scene, &s2, &dir, None, false).unwrap();
    assert!(matches!(r, BakeReport::Written { .. }));
    assert!(Lightmaps::load(&dir).is_ok());
    let _ = first;
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tiles_merge_into_exactly_the_single_bake() {
    let scene = floor_and_box();
    let s = BakeSettings {
        texels_per_unit: 6.0,
        samples: 4,
        bounces: 2,
        seed: 3,
        ..all()
    };
    let single = tmp("single");
    bake_to_dir(&scene, &s, &single, None, false).unwrap();
    let tiled = tmp("tiled");
    for i in [2, 0, 1] {
        let (r, _) =
            bake_to_dir(&scene, &s, &tiled, Some(Tile { index: i, count: 3 }), false).unwrap();
        assert!(matches!(r, BakeReport::Share { .. }), "{r:?}");
    }
    // Merging with a share missing is a clear error.
    let shares: Vec<PathBuf> = std::fs::read_dir(tiled.join("shares"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(shares.len(), 3);
    let kept = std::fs::read(&shares[0]).unwrap();
    std::fs::remove_file(&shares[0]).unwrap();
    let err = merge_dir(&scene, &tiled).unwrap_err();
    assert!(err.to_string().contains("missing shares"), "{err}");
    std::fs::write(&shares[0], kept).unwrap();
    merge_dir(&scene, &tiled).unwrap();
    let a = Lightmaps::load(&single).unwrap();
    let b = Lightmaps::load(&tiled).unwrap();
    assert_eq!(
        a.manifest.atlases, b.manifest.atlases,
        "same files, same hashes"
    );
    assert_eq!(a.atlases, b.atlases);
    assert_eq!(a.manifest.instances, b.manifest.instances);
    let (r, _) = bake_to_dir(&scene, &s, &tiled, None, false).unwrap();
    assert!(matches!(r, BakeReport::UpToDate { .. }));
    for d in [single, tiled] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let scene = floor_and_box();
    let s = BakeSettings {
        texels_per_unit: 6.0,
        samples: 4,
        bounces: 3,
        ..all()
    };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| bake(&scene, &s, false).unwrap())
    };
    let (one, two) = (run(1), run(3));
    assert_eq!(one.atlases, two.atlases);
    assert!(one.atlases[0].pixels.iter().any(|p| p[0] > 0.0));
}

#[test]
fn texels_inside_geometry_are_invalid_and_filled() {
    let mut scene = floor_and_box();
    // Sunlight from straight above: the whole floor but the box's footprint is lit
    // alike, and the footprint (inside the box) must be filled from it.
    scene.lights[0] = SceneLight {
        name: "sun".into(),
        kind: LightKind::Directional {
            color: Vec3::ONE,
            illuminance: 2.0,
        },
        world: Mat4::from_quat(Quat::from_rotation_arc(Vec3::NEG_Z, Vec3::NEG_Y)),
    };
    let s = BakeSettings {
        texels_per_unit: 10.0,
        samples: 1,
        bounces: 0,
        ..all()
    };
    let out = bake(&scene, &s, false).unwrap();
    // The floor under the box (1 x 1 of 4 x 4, about 10 x 10 texels) is inside it.
    let inv = out.manifest.figures.invalid_texels as f64;
    assert!(inv > 90.0 && inv < 150.0, "{inv} invalid texels");
    for img in &out.atlases {
        assert!(
            img.pixels
                .iter()
                .all(|p| p.iter().all(|v| v.is_finite() && *v >= 0.0))
        );
    }
    let maps = Lightmaps::new(out.manifest.clone(), out.atlases.clone());
    let floor = sample_points(&scene, &maps, 500);
    let under = floor
        .iter()
        .filter(|(p, _)| p.x.abs() < 0.45 && p.z.abs() < 0.45)
        .count();
    assert!(under > 10);
    for (p, e) in &floor {
        assert!((e.x - 2.0).abs() < 0.02, "floor at {p}: {e}");
    }
    save_image(
        "bake_box_on_floor",
        &out.atlases[0].to_display(1.0 / std::f32::consts::PI),
    );
}

#[test]
fn seams_of_smooth_surfaces_are_stitched() {
    let mut scene = Scene::default();
    add(
        &mut scene,
        sphere(12, 24),
        Material::default(),
        Mat4::IDENTITY,
    );
    scene.lights.push(SceneLight {
        name: "bulb".into(),
        kind: LightKind::Point {
            color: Vec3::ONE,
            intensity: 8.0,
            range: 100.0,
            radius: 0.0,
        },
        world: Mat4::from_translation(Vec3::new(1.0, 3.0, 2.0)),
    });
    let s = BakeSettings {
        texels_per_unit: 12.0,
        samples: 1,
        bounces: 0,
        ..all()
    };
    let out = bake(&scene, &s, false).unwrap();
    let (before, after) = out.seam_error;
    assert!(
        before > 0.0 && after < 0.5 * before,
        "seams {before} -> {after}"
    );
    save_image(
        "bake_sphere",
        &out.atlases[0].to_display(1.0 / std::f32::consts::PI),
    );
}

#[test]
fn bad_inputs_are_typed_errors_or_warnings() {
    let scene = lit_plane(5.0, 1.0);
    let tpu = |t: f32| BakeSettings {
        texels_per_unit: t,
        ..all()
    };
    for t in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        assert!(matches!(
            bake(&scene, &tpu(t), false),
            Err(BakeError::TexelDensity(_))
        ));
    }
    let e = bake(&scene, &tpu(1e6), false).unwrap_err();
    assert!(matches!(e, BakeError::TooManyTexels { .. }), "{e}");
    assert!(e.to_string().contains("limit"), "{e}");
    let e = bake(
        &scene,
        &BakeSettings {
            texels_per_unit: 100.0,
            max_atlas_size: 64,
            ..all()
        },
        false,
    )
    .unwrap_err();
    assert!(
        matches!(e, BakeError::ChartTooLarge { limit: 64, .. }),
        "{e}"
    );
    assert!(matches!(
        bake(
            &scene,
            &BakeSettings {
                samples: 0,
                ..all()
            },
            false
        ),
        Err(BakeError::ZeroSamples)
    ));
    let mut broken = scene.clone();
    broken.instances[0].mesh = lamplight::scene::MeshId(7);
    assert!(matches!(
        bake(&broken, &tpu(4.0), false),
        Err(BakeError::MissingMesh { mesh: 7, .. })
    ));
    // Nothing marked static by extras.
    let e = bake(&scene, &BakeSettings::default(), false).unwrap_err();
    assert!(e.to_string().contains("lamplight_static"), "{e}");
    // Zero lights: black lightmaps and a warning, not an error.
    let mut dark = scene.clone();
    dark.lights.clear();
    let out = bake(&dark, &tpu(4.0), false).unwrap();
    assert!(out.manifest.warnings.iter().any(|w| w.contains("black")));
    assert!(out.atlases[0].pixels.iter().all(|p| *p == [0.0; 3]));
    // Lights not marked baked are left out with `extras`.
    let out = bake(
        &scene,
        &BakeSettings {
            texels_per_unit: 4.0,
            lights: Selection::Extras,
            ..all()
        },
        false,
    )
    .unwrap();
    assert!(out.manifest.baked_lights.is_empty());
    // Degenerate triangles, a non-manifold fan and no normals: baked with warnings.
    let mut messy = scene.clone();
    let mesh = MeshData::new(
        "messy",
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.5],
            [2.0, 0.0, 0.0],
        ],
        None,
        None,
        vec![0, 1, 2, 0, 1, 3, 0, 1, 4, 0, 5, 1, 1, 1, 2],
    );
    add(
        &mut messy,
        mesh,
        Material::default(),
        Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
    );
    let out = bake(&messy, &tpu(8.0), false).unwrap();
    let w = out.manifest.warnings.join("\n");
    assert!(w.contains("degenerate"), "{w}");
    assert!(w.contains("non-manifold"), "{w}");
    assert!(
        out.atlases[0]
            .pixels
            .iter()
            .all(|p| p.iter().all(|c| c.is_finite()))
    );
    // Overlapping TEXCOORD_1 is measured and reported.
    let mut overlapping = scene.clone();
    let mut m = plane(1.0);
    m.uv1 = Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 0.0]]);
    overlapping.assets.meshes[0] = m;
    let out = bake(&overlapping, &tpu(8.0), false).unwrap();
    let w = out.manifest.warnings.join("\n");
    assert!(w.contains("overlap on"), "{w}");
    // A proper TEXCOORD_1 is used as is, without a warning.
    let mut good = scene.clone();
    let mut m = plane(1.0);
    m.uv1 = Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    good.assets.meshes[0] = m;
    let out = bake(&good, &tpu(8.0), false).unwrap();
    assert!(
        out.manifest.warnings.is_empty(),
        "{:?}",
        out.manifest.warnings
    );
    assert_eq!(
        out.manifest.instances[0].uv_source,
        lamplight::bake::manifest::UvSource::Texcoord1
    );
    assert!(Tile::parse("3/3").is_err() && Tile::parse("a/2").is_err());
    assert_eq!(Tile::parse("1/4"), Ok(Tile { index: 1, count: 4 }));
}

/// The Cornell box from `assets/`, its flags read from the glTF extras.
fn cornell() -> Scene {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/scenes/cornell_box.gltf"
    );
    lamplight::scene::load_gltf(std::path::Path::new(path)).unwrap()
}

#[test]
fn cornell_box_final_frame_matches_the_path_tracer() {
    let mut scene = cornell();
    assert_eq!(scene.static_instances.len(), scene.instances.len());
    assert_eq!(scene.instances.len(), 8);
    // The reference reaches emissive surfaces only by hitting them, which converges
    // slowly; here the light quad is replaced by a spherical light below it, which both
    // sample directly (the benchmark uses the emissive quad).
    for m in &mut scene.assets.materials {
        m.emissive = [0.0; 3];
    }
    scene.lights.push(SceneLight {
        name: "sphere".into(),
        kind: LightKind::Point {
            color: Vec3::new(1.0, 0.75, 0.35),
            intensity: 0.4,
            range: 100.0,
            radius: 0.03,
        },
        world: Mat4::from_translation(Vec3::new(0.278, 0.5, 0.2795)),
    });
    let settings = BakeSettings {
        texels_per_unit: 96.0,
        samples: 64,
        bounces: 2,
        lights: Selection::All,
        ..BakeSettings::default()
    };
    let out = bake(&scene, &settings, false).unwrap();
    let maps = Lightmaps::new(out.manifest.clone(), out.atlases.clone());
    let view = ViewSettings {
        ambient: Vec3::ZERO,
        ..Default::default()
    };
    let frame = FrameData::from_scene(&scene, 64, 64, view);
    let baked = render_lightmapped(&scene, &frame, &maps);
    let reference = render_reference(
        &frame,
        &ReferenceSettings {
            spp: 256,
            seed: 1,
            effects: Effects {
                shadows: true,
                area_lights: true,
                indirect_bounces: 2,
                ..Default::default()
            },
            pixel_jitter: false,
            diffuse_only: true,
            environment_sampling: true,
        },
        false,
    )
    .unwrap();
    save_image("bake_cornell_lightmapped", &baked.to_display(1.0));
    save_image("bake_cornell_reference", &reference.to_display(1.0));
    let err = relmse(&baked, &reference).unwrap().value;
    eprintln!("final frame relMSE {err}");
    assert!(err < 0.05, "relMSE {err}");
    // Not dark: the mean matches within 10%.
    let mean = |i: &HdrImage| i.pixels.iter().map(|p| p[0] + p[1] + p[2]).sum::<f32>();
    let ratio = mean(&baked) / mean(&reference);
    assert!((0.9..1.1).contains(&ratio), "brightness ratio {ratio}");
    // Without the bounces the same comparator fails.
    let direct = bake(
        &scene,
        &BakeSettings {
            bounces: 0,
            ..settings
        },
        false,
    )
    .unwrap();
    let direct = render_lightmapped(
        &scene,
        &frame,
        &Lightmaps::new(direct.manifest, direct.atlases),
    );
    let wrong = relmse(&direct, &reference).unwrap().value;
    eprintln!("direct-only relMSE {wrong}");
    assert!(wrong > 0.05, "direct-only relMSE {wrong}");
    let _ = Vec2::ZERO;
}

fn bin() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_lamplight"));
    c.env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY");
    c
}

#[test]
fn bake_command_writes_reports_up_to_date_and_merges_tiles() {
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/scenes/cornell_box.gltf"
    );
    let (single, tiled) = (tmp("cli-single"), tmp("cli-tiled"));
    let bake = |out: &PathBuf, extra: &[&str]| {
        let o = bin()
            .args(["bake", scene, "--out", out.to_str().unwrap()])
            .args([
                "--texels-per-unit",
                "24",
                "--samples",
                "4",
                "--bounces",
                "1",
            ])
            .args(extra)
            .output()
            .unwrap();
        let text =
            String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
        (o.status.success(), text)
    };
    let (ok, text) = bake(&single, &["--quiet"]);
    assert!(ok && text.contains("baked"), "{text}");
    let (ok, text) = bake(&single, &["--quiet"]);
    assert!(ok && text.contains("up to date"), "{text}");
    for t in ["0/2", "1/2"] {
        let (ok, text) = bake(&tiled, &["--quiet", "--tile", t]);
        assert!(ok && text.contains("share"), "{text}");
    }
    let o = bin()
        .args(["bake-merge", scene, "--out", tiled.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |d: &PathBuf| std::fs::read_to_string(d.join("manifest.json")).unwrap();
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(&read(&single)).unwrap(),
        serde_json::from_str(&read(&tiled)).unwrap(),
    );
    assert_eq!(a["atlases"], b["atlases"], "merged atlases differ");
    let o = bin()
        .args(["bake", scene, "--out", tiled.to_str().unwrap()])
        .args(["--texels-per-unit", "1e7", "--quiet"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && text.contains("limit"), "{text}");
    let (ok, text) = bake(&tiled, &["--quiet", "--tile", "2/2"]);
    assert!(!ok && text.contains("I < N"), "{text}");
    let (ok, text) = bake(&tiled, &["--quiet", "--static", "none"]);
    assert!(!ok && text.contains("extras"), "{text}");
    for d in [single, tiled] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

fn floor_and_box() -> Scene {
    two_boxes(Material {
        base_color: [0.8, 0.2, 0.1, 1.0],
        ..Default::default()
    })
}

/// A 2 x 2 floor and, 1 m above it, a 1 m emissive square facing down (`facing`) or up.
fn emitter_over_floor(facing: bool, double_sided: bool) -> Scene {
    let mut s = Scene::default();
    add(&mut s, plane(1.0), Material::default(), Mat4::IDENTITY);
    let flip = if facing {
        Mat4::from_rotation_x(std::f32::consts::PI)
    } else {
        Mat4::IDENTITY
    };
    let lamp = Material {
        base_color: [0.0, 0.0, 0.0, 1.0],
        emissive: [5.0, 5.0, 5.0],
        double_sided,
        ..Default::default()
    };
    add(
        &mut s,
        plane(0.5),
        lamp,
        Mat4::from_translation(Vec3::Y) * flip,
    );
    s
}

#[test]
fn double_sided_emitters_light_from_both_faces() {
    let settings = BakeSettings {
        texels_per_unit: 8.0,
        samples: 64,
        bounces: 0,
        ..all()
    };
    let mean = |facing, double_sided| {
        let scene = emitter_over_floor(facing, double_sided);
        let out = bake(&scene, &settings, false).unwrap();
        let maps = Lightmaps::new(out.manifest.clone(), out.atlases.clone());
        let pts = sample_points(&scene, &maps, 2000);
        pts.iter().map(|p| p.1.x as f64).sum::<f64>() / pts.len() as f64
    };
    let facing = mean(true, false);
    let away_double = mean(false, true);
    let away_single = mean(false, false);
    eprintln!(
        "bake, emitter over floor: facing {facing:.4}, away double-sided {away_double:.4}, \
         away single-sided {away_single:.4}"
    );
    // Not dark: a few W/m² under a 5-nit square 1 m up.
    assert!(facing > 1.0, "{facing}");
    assert!(
        (away_double / facing - 1.0).abs() < 0.02,
        "{away_double} vs {facing}"
    );
    assert_eq!(away_single, 0.0);
}

#[test]
fn alpha_cut_out_occluders_let_baked_light_through() {
    // A quad between the light and the floor: opaque it shadows the whole floor; masked
    // with alpha 0 it is not there.
    let bake_with = |alpha_mode| {
        let mut scene = lit_plane(5.0, 1.0);
        let blocker = Material {
            base_color: [0.5, 0.5, 0.5, 0.0],
            alpha_mode,
            double_sided: true,
            ..Default::default()
        };
        add(
            &mut scene,
            plane(5.0),
            blocker,
            Mat4::from_translation(Vec3::new(0.0, 0.5, 0.0)),
        );
        let settings = BakeSettings {
            texels_per_unit: 8.0,
            samples: 1,
            bounces: 1,
            ..all()
        };
        let out = bake(&scene, &settings, false).unwrap();
        let maps = Lightmaps::new(out.manifest.clone(), out.atlases.clone());
        sample_points(&scene, &maps, 500)
    };
    let open = bake_with(lamplight::scene::AlphaMode::Mask { cutoff: 0.5 });
    let light = Vec3::new(0.3, 1.0, -0.2);
    for (p, e) in &open {
        let d = light - *p;
        let want = 5.0 * (d.y / d.length()) / d.length_squared();
        assert!((e.x - want).abs() < 0.05 * want, "{p}: {} vs {want}", e.x);
    }
    let shut = bake_with(lamplight::scene::AlphaMode::Opaque);
    assert!(
        shut.iter().all(|(_, e)| e.x < 1e-3),
        "the opaque blocker must shadow"
    );
}
