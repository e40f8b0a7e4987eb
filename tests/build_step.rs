//! `bake::build_step`: bakes a glTF file when its content changed, lists the scene and
//! its buffers for cargo, leaves an up-to-date bake alone, and fails with a readable,
//! typed error.

use lamplight::bake::{BakeError, BakeSettings, BuildStepError, Selection, bake_if_changed};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "lamplight-build-step-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn settings() -> BakeSettings {
    BakeSettings {
        texels_per_unit: 4.0,
        samples: 4,
        bounces: 1,
        statics: Selection::All,
        lights: Selection::All,
        ..Default::default()
    }
}

/// A 4 x 4 floor (its vertices in `floor.bin`) under a point light, as a .gltf.
fn write_scene(dir: &Path, lift: f32) -> PathBuf {
    let p: [[f32; 3]; 4] = [
        [-2.0, lift, -2.0],
        [2.0, 0.0, -2.0],
        [2.0, 0.0, 2.0],
        [-2.0, 0.0, 2.0],
    ];
    let mut bin = Vec::new();
    for v in p {
        for c in v {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for _ in 0..4 {
        for c in [0.0f32, 1.0, 0.0] {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in [0u16, 2, 1, 0, 3, 2] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    std::fs::write(dir.join("floor.bin"), &bin).unwrap();
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1.0, 0.9, 0.8], "intensity": 30.0, "range": 20.0}
        ]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "floor", "mesh": 0},
            {"name": "bulb", "translation": [0.0, 2.0, 0.0],
             "extensions": {"KHR_lights_punctual": {"light": 0}}}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}]}],
        "buffers": [{"uri": "floor.bin", "byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 48},
            {"buffer": 0, "byteOffset": 96, "byteLength": 12}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-2.0, 0.0, -2.0], "max": [2.0, lift.max(0.0), 2.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ]
    });
    let path = dir.join("floor.gltf");
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    path
}

fn manifest_hash(dir: &Path) -> String {
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    m["input_hash"].as_str().unwrap().to_string()
}

#[test]
fn bakes_once_then_only_when_the_content_changes() {
    let dir = tmp("rebake");
    let scene = write_scene(&dir, 0.0);
    let out = dir.join("bake");

    let first = bake_if_changed(&scene, &out, &settings()).unwrap();
    assert!(first.baked);
    assert_eq!(first.inputs, vec![scene.clone(), dir.join("floor.bin")]);
    let hash = manifest_hash(&out);

    let second = bake_if_changed(&scene, &out, &settings()).unwrap();
    assert!(!second.baked, "an unchanged scene is not baked again");
    assert_eq!(manifest_hash(&out), hash);

    // A touch that leaves the bytes as they were changes no content hash.
    let bin = std::fs::read(dir.join("floor.bin")).unwrap();
    std::fs::write(dir.join("floor.bin"), &bin).unwrap();
    assert!(!bake_if_changed(&scene, &out, &settings()).unwrap().baked);

    // New bytes in the buffer (one vertex raised) are a new bake.
    write_scene(&dir, 0.5);
    let third = bake_if_changed(&scene, &out, &settings()).unwrap();
    assert!(third.baked, "a changed buffer is baked again");
    assert_ne!(manifest_hash(&out), hash);

    // So are new settings.
    let denser = BakeSettings {
        texels_per_unit: 6.0,
        ..settings()
    };
    assert!(bake_if_changed(&scene, &out, &denser).unwrap().baked);
    assert!(!bake_if_changed(&scene, &out, &denser).unwrap().baked);

    // A damaged atlas is not taken as up to date.
    let atlas = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "exr"))
        .unwrap();
    std::fs::write(&atlas, b"not an exr").unwrap();
    assert!(bake_if_changed(&scene, &out, &denser).unwrap().baked);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn build_step_reports_the_same_as_bake_if_changed() {
    let dir = tmp("step");
    let scene = write_scene(&dir, 0.0);
    let out = dir.join("bake");
    let r = lamplight::bake::build_step(&scene, &out, &settings()).unwrap();
    assert!(r.baked && r.manifest == out.join("manifest.json"));
    assert_eq!(r.inputs, lamplight::bake::scene_inputs(&scene));
    assert!(
        !lamplight::bake::build_step(&scene, &out, &settings())
            .unwrap()
            .baked
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn broken_scenes_give_typed_errors_naming_the_file() {
    let dir = tmp("broken");
    let scene = write_scene(&dir, 0.0);
    let out = dir.join("bake");

    // Truncated JSON.
    let text = std::fs::read(&scene).unwrap();
    let cut = dir.join("cut.gltf");
    std::fs::write(&cut, &text[..text.len() / 2]).unwrap();
    let e = bake_if_changed(&cut, &out, &settings()).unwrap_err();
    assert!(matches!(e, BuildStepError::Scene { .. }), "{e:?}");
    assert!(e.to_string().contains("cut.gltf"), "{e}");

    // A buffer that is not there.
    std::fs::remove_file(dir.join("floor.bin")).unwrap();
    let e = bake_if_changed(&scene, &out, &settings()).unwrap_err();
    assert!(matches!(e, BuildStepError::Scene { .. }), "{e:?}");
    assert!(e.to_string().contains("floor.gltf"), "{e}");

    // A scene that loads but has nothing to bake (no static marks, extras selection).
    write_scene(&dir, 0.0);
    let by_extras = BakeSettings {
        statics: Selection::Extras,
        ..settings()
    };
    let e = bake_if_changed(&scene, &out, &by_extras).unwrap_err();
    assert!(
        matches!(
            e,
            BuildStepError::Bake {
                source: BakeError::NoStaticInstances { .. },
                ..
            }
        ),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("floor.gltf") && msg.contains("lamplight_static"),
        "{msg}"
    );
    assert!(!out.join("manifest.json").exists(), "nothing half-written");

    // A missing file.
    let e = bake_if_changed(&dir.join("nope.gltf"), &out, &settings()).unwrap_err();
    assert!(e.to_string().contains("nope.gltf"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn build_steps_at_once_take_turns_on_one_directory() {
    let dir = tmp("turns");
    let scene = write_scene(&dir, 0.0);
    let out = dir.join("lightmaps");
    let reports: Vec<_> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..4)
            .map(|_| s.spawn(|| bake_if_changed(&scene, &out, &settings())))
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    let baked = reports
        .iter()
        .map(|r| r.as_ref().expect("every build step succeeds"))
        .filter(|r| r.baked)
        .count();
    assert_eq!(baked, 1, "one step bakes, the others find it up to date");
    assert!(dir.join(".lightmaps.lock").exists());
    assert!(lamplight::bake::Lightmaps::load(&out).is_ok());
    std::fs::remove_dir_all(&dir).ok();
}
