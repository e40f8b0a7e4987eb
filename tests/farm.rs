//! Baking on a farm: shares from a scheduler's environment, strict merging (missing,
//! stale, foreign, damaged shares are refused and nothing is written), `bake-status`,
//! and defaults that fit a scene from another tool (millimetres, no lamplight extras).
//! The real-Slurm run is `scripts/test-slurm-bake`; nothing here needs Slurm.

mod common;

use common::two_boxes;
use glam::{Mat4, Vec3};
use lamplight::bake::shares::{self, ShareHeader};
use lamplight::bake::{
    BakeError, BakeReport, BakeSettings, Lightmaps, MergeOptions, Selection, ShareState, Tile,
    TileEnvError, bake_status, bake_to_dir, merge_dir, merge_dir_with, texels_per_unit_for_budget,
    tile_from_vars,
};
use lamplight::scene::{Material, Scene};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lamplight-farm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
    let m: HashMap<&str, &str> = vars.iter().copied().collect();
    move |k| m.get(k).map(|v| v.to_string())
}

#[test]
fn shares_come_from_slurm_or_kubernetes_and_bad_environments_are_named() {
    let t = |vars: &[(&str, &str)], shares: Option<u32>| tile_from_vars(env(vars), shares);
    let tile = |index, count| Tile { index, count };
    // A whole Slurm array 0-3: the count from the array itself.
    let full = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
        ("SLURM_ARRAY_TASK_MIN", "0"),
        ("SLURM_ARRAY_TASK_MAX", "3"),
        ("SLURM_ARRAY_JOB_ID", "57"),
    ];
    let s = t(&full, None).unwrap();
    assert_eq!(s.tile, tile(2, 4));
    assert!(
        s.source.contains("Slurm array job 57, task 2"),
        "{}",
        s.source
    );
    // Without COUNT (older Slurm), MAX + 1.
    let no_count = [("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_MAX", "7")];
    assert_eq!(t(&no_count, None).unwrap().tile, tile(1, 8));
    // A re-run of task 2 alone: its array is just {2}; the count must be given.
    let rerun = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "1"),
        ("SLURM_ARRAY_TASK_MIN", "2"),
        ("SLURM_ARRAY_TASK_MAX", "2"),
    ];
    assert_eq!(t(&rerun, None), Err(TileEnvError::PartialArray { min: 2 }));
    assert_eq!(t(&rerun, Some(4)).unwrap().tile, tile(2, 4));
    let mut with_env = rerun.to_vec();
    with_env.push(("LAMPLIGHT_BAKE_SHARES", "4"));
    assert_eq!(t(&with_env, None).unwrap().tile, tile(2, 4));
    // --shares wins over the variable.
    assert_eq!(t(&with_env, Some(5)).unwrap().tile, tile(2, 5));
    // A stepped array 0-6:2 is not 0..N-1.
    let stepped = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
        ("SLURM_ARRAY_TASK_MIN", "0"),
        ("SLURM_ARRAY_TASK_MAX", "6"),
    ];
    assert!(matches!(
        t(&stepped, None),
        Err(TileEnvError::NotContiguous { count: 4, max: 6 })
    ));
    // Kubernetes Indexed Job: the index from the pod, the count from us.
    let pod = [("JOB_COMPLETION_INDEX", "3")];
    assert_eq!(
        t(&pod, None),
        Err(TileEnvError::NoCount {
            var: "JOB_COMPLETION_INDEX"
        })
    );
    let pod_n = [
        ("JOB_COMPLETION_INDEX", "3"),
        ("LAMPLIGHT_BAKE_SHARES", "4"),
    ];
    let s = t(&pod_n, None).unwrap();
    assert_eq!(s.tile, tile(3, 4));
    assert!(s.source.contains("Kubernetes"), "{}", s.source);
    assert!(matches!(
        t(&pod, Some(3)),
        Err(TileEnvError::OutOfRange {
            index: 3,
            count: 3,
            ..
        })
    ));
    // Neither, both, garbage, zero.
    let e = t(&[], None).unwrap_err();
    assert_eq!(e, TileEnvError::NoScheduler);
    let text = e.to_string();
    assert!(
        text.contains("SLURM_ARRAY_TASK_ID") && text.contains("JOB_COMPLETION_INDEX"),
        "{text}"
    );
    assert_eq!(
        t(
            &[("SLURM_ARRAY_TASK_ID", "0"), ("JOB_COMPLETION_INDEX", "0")],
            Some(2)
        ),
        Err(TileEnvError::Ambiguous)
    );
    assert!(matches!(
        t(&[("JOB_COMPLETION_INDEX", "two")], Some(2)),
        Err(TileEnvError::NotANumber { .. })
    ));
    assert_eq!(
        t(&[("JOB_COMPLETION_INDEX", "0")], Some(0)),
        Err(TileEnvError::ZeroCount)
    );
}

fn settings() -> BakeSettings {
    BakeSettings {
        texels_per_unit: 6.0,
        samples: 4,
        bounces: 1,
        seed: 5,
        statics: Selection::All,
        lights: Selection::All,
        ..Default::default()
    }
}

fn share(scene: &Scene, s: &BakeSettings, dir: &Path, index: u32, count: u32) -> BakeReport {
    bake_to_dir(scene, s, dir, Some(Tile { index, count }), false)
        .unwrap()
        .0
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn assert_nothing_merged(dir: &Path) {
    let f = files(dir);
    assert!(
        !f.iter()
            .any(|n| n == "manifest.json" || n.ends_with(".exr")),
        "a refused merge wrote {f:?}"
    );
}

#[test]
fn merge_refuses_missing_shares_and_a_failed_share_is_rerun_alone() {
    let scene = floor_and_box();
    let s = settings();
    let single = tmp("single");
    bake_to_dir(&scene, &s, &single, None, false).unwrap();
    let dir = tmp("missing");
    for i in [3, 0, 1] {
        let r = share(&scene, &s, &dir, i, 4);
        assert!(matches!(r, BakeReport::Share { .. }), "{r:?}");
    }
    // Finished shares are up to date; nothing is traced again.
    assert!(matches!(
        share(&scene, &s, &dir, 1, 4),
        BakeReport::UpToDate { .. }
    ));
    // Share 2 "failed": a marker from a process that is gone (a pid that cannot exist).
    let hash = lamplight::bake::input_hash_of(&scene, &s).unwrap();
    let (mut h, _) = shares::read_share(&shares::share_path(
        &dir,
        &hash,
        Tile { index: 0, count: 4 },
    ))
    .unwrap();
    h.index = 2;
    h.pid = u32::MAX - 1;
    h.host = shares::hostname();
    h.job = Some("Slurm job 99_2".into());
    std::fs::write(
        shares::marker_path(&dir, &hash, Tile { index: 2, count: 4 }),
        serde_json::to_vec(&h).unwrap(),
    )
    .unwrap();
    // An interrupted atomic write leaves only a hidden temporary file: not a share.
    let partial = dir.join("shares").join(format!(
        ".{}-2-of-4.bin.4242.tmp",
        lamplight::bake::shares::short(&hash)
    ));
    std::fs::write(&partial, b"LLSHARE1 half a share").unwrap();
    let e = merge_dir(&scene, &dir).unwrap_err();
    let text = e.to_string();
    assert!(
        matches!(&e, BakeError::Merge(lamplight::bake::MergeError::MissingShares { count: 4, missing, .. }) if missing == &[2]),
        "{e:?}"
    );
    assert!(
        text.contains("missing shares 2/4 (1 of 4)") && text.contains("--tile 2/4"),
        "{text}"
    );
    assert_nothing_merged(&dir);
    // The status names it, with the marker's story, and estimates the time left.
    let st = bake_status(&dir, Some(&scene)).unwrap();
    assert!(!st.complete() && !st.merged);
    let c = st.current.as_ref().unwrap();
    assert_eq!(c.count, 4);
    assert_eq!(c.missing(), vec![Tile { index: 2, count: 4 }]);
    assert!(matches!(
        c.shares[2],
        ShareState::Started {
            alive: Some(false),
            ..
        }
    ));
    assert!(c.eta_seconds.is_some_and(|s| s >= 0.0), "{c:?}");
    let shown = st.to_string();
    assert!(shown.contains("done     3/4"), "{shown}");
    assert!(
        shown.contains("2/4: started")
            && shown.contains("Slurm job 99_2")
            && shown.contains("gone"),
        "{shown}"
    );
    assert!(shown.contains("ETA      about"), "{shown}");
    assert!(st.damaged.is_empty(), "{st}");
    std::fs::remove_file(&partial).unwrap();
    // Re-run share 2 alone: the marker goes, the set is complete, the merge is exact.
    share(&scene, &s, &dir, 2, 4);
    assert!(
        !files(&dir.join("shares"))
            .iter()
            .any(|f| f.ends_with(".started")),
        "{:?}",
        files(&dir.join("shares"))
    );
    let st = bake_status(&dir, None).unwrap();
    assert!(st.complete(), "{st}");
    assert!(st.to_string().contains("ready for bake-merge"), "{st}");
    let (r, _) = merge_dir(&scene, &dir).unwrap();
    assert!(matches!(r, BakeReport::Written { .. }), "{r:?}");
    let (a, b) = (
        Lightmaps::load(&single).unwrap(),
        Lightmaps::load(&dir).unwrap(),
    );
    assert_eq!(a.manifest.atlases, b.manifest.atlases);
    assert_eq!(a.atlases, b.atlases);
    assert!(files(&dir.join("shares")).is_empty());
    // Merging again, or baking a share again, is up to date.
    assert!(matches!(
        merge_dir(&scene, &dir).unwrap().0,
        BakeReport::UpToDate { .. }
    ));
    assert!(matches!(
        share(&scene, &s, &dir, 2, 4),
        BakeReport::UpToDate { .. }
    ));
    let st = bake_status(&dir, Some(&scene)).unwrap();
    assert!(st.merged && st.complete(), "{st}");
    for d in [single, dir] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn merge_refuses_shares_of_other_settings_or_inputs_and_damaged_ones() {
    let scene = floor_and_box();
    let s = settings();
    let dir = tmp("stale");
    share(&scene, &s, &dir, 0, 2);
    share(&scene, &s, &dir, 1, 2);
    // A share of other settings beside a complete set: refused, nothing written.
    let other = BakeSettings { samples: 8, ..s };
    share(&scene, &other, &dir, 0, 2);
    let e = merge_dir(&scene, &dir).unwrap_err();
    assert!(
        matches!(
            &e,
            BakeError::Merge(lamplight::bake::MergeError::Ambiguous { .. })
        ),
        "two sets match this scene: {e}"
    );
    assert_nothing_merged(&dir);
    // The same with a share from an older version of the scene: the current set is
    // the one that matches, the other is stale.
    let dir2 = tmp("stale2");
    let mut old = scene.clone();
    old.lights[0].world = Mat4::from_translation(Vec3::new(0.0, 3.0, 0.0));
    share(&old, &s, &dir2, 1, 2);
    share(&scene, &s, &dir2, 0, 2);
    share(&scene, &s, &dir2, 1, 2);
    let e = merge_dir(&scene, &dir2).unwrap_err();
    let text = e.to_string();
    assert!(
        matches!(&e, BakeError::Merge(lamplight::bake::MergeError::StaleShares { files, .. }) if files.len() == 1),
        "{e:?}"
    );
    assert!(
        text.contains("other inputs") && text.contains("--discard-stale"),
        "{text}"
    );
    assert_nothing_merged(&dir2);
    let st = bake_status(&dir2, Some(&scene)).unwrap();
    assert_eq!(st.stale.len(), 1, "{st}");
    assert!(st.to_string().contains("stale    1 file(s)"), "{st}");
    // Other settings are named as such.
    let dir3 = tmp("stale3");
    share(&scene, &s, &dir3, 0, 2);
    share(&scene, &s, &dir3, 1, 2);
    share(&old, &other, &dir3, 0, 2);
    let text = merge_dir(&scene, &dir3).unwrap_err().to_string();
    assert!(text.contains("samples 8 (this bake: 4)"), "{text}");
    // --discard-stale merges the set that matches and deletes the other.
    let (r, _) = merge_dir_with(
        &scene,
        &dir2,
        MergeOptions {
            discard_stale: true,
        },
    )
    .unwrap();
    assert!(matches!(r, BakeReport::Written { .. }));
    assert!(files(&dir2.join("shares")).is_empty());
    // Shares of another scene altogether: refused.
    let dir4 = tmp("foreign");
    share(&old, &s, &dir4, 0, 1);
    let e = merge_dir(&scene, &dir4).unwrap_err();
    assert!(
        matches!(
            &e,
            BakeError::Merge(lamplight::bake::MergeError::OtherInputs { .. })
        ),
        "{e:?}"
    );
    assert!(bake_status(&dir4, Some(&scene)).unwrap().scene_changed);
    assert_nothing_merged(&dir4);
    // Split two ways with the same settings: refused.
    let dir5 = tmp("mixed");
    share(&scene, &s, &dir5, 0, 2);
    share(&scene, &s, &dir5, 1, 3);
    let e = merge_dir(&scene, &dir5).unwrap_err();
    assert!(
        matches!(
            &e,
            BakeError::Merge(lamplight::bake::MergeError::MixedCounts { .. })
        ),
        "{e:?}"
    );
    assert_nothing_merged(&dir5);
    // A damaged (truncated) share: refused, named by the status.
    let dir6 = tmp("damaged");
    share(&scene, &s, &dir6, 0, 2);
    share(&scene, &s, &dir6, 1, 2);
    let hash = lamplight::bake::input_hash_of(&scene, &s).unwrap();
    let p = shares::share_path(&dir6, &hash, Tile { index: 1, count: 2 });
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() - 7]).unwrap();
    let e = merge_dir(&scene, &dir6).unwrap_err();
    assert!(
        matches!(
            &e,
            BakeError::Merge(lamplight::bake::MergeError::Damaged { .. })
        ),
        "{e:?}"
    );
    assert_nothing_merged(&dir6);
    let st = bake_status(&dir6, None).unwrap();
    assert_eq!(st.damaged.len(), 1);
    assert!(st.to_string().contains("damaged"), "{st}");
    // ... and re-baking the damaged share replaces it.
    assert!(matches!(
        share(&scene, &s, &dir6, 1, 2),
        BakeReport::Share { .. }
    ));
    merge_dir(&scene, &dir6).unwrap();
    // No shares at all.
    let empty = tmp("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert!(matches!(
        merge_dir(&scene, &empty),
        Err(BakeError::Merge(
            lamplight::bake::MergeError::NoShares { .. }
        ))
    ));
    for d in [dir, dir2, dir3, dir4, dir5, dir6, empty] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn share_headers_round_trip_and_old_headers_still_read() {
    // A header without the farm fields (written before them) still parses.
    let json = r#"{"input_hash":"ab","settings":{"texels_per_unit":1.0,"samples":1,"bounces":0,"seed":0,"padding":2,"max_atlas_size":4096,"denoise":false,"statics":"all","lights":"all"},"index":0,"count":1,"start":0,"end":0,"rays":0,"seconds":1.5}"#;
    let h: ShareHeader = serde_json::from_str(json).unwrap();
    assert_eq!(h.wall_seconds(), 1.5);
    assert_eq!(h.texels_total, 0);
    // A hand-made share with an odd hash: a typed refusal and a status, no panic.
    let dir = tmp("odd");
    std::fs::create_dir_all(dir.join("shares")).unwrap();
    // 12 bytes in is inside a two-byte character.
    let json = json.replace("\"ab\"", "\"a\u{e9}\u{e9}\u{e9}\u{e9}\u{e9}\u{e9}\u{e9}\"");
    let mut bytes = b"LLSHARE1".to_vec();
    bytes.extend_from_slice(&(json.len() as u64).to_le_bytes());
    bytes.extend_from_slice(json.as_bytes());
    std::fs::write(dir.join("shares").join("odd.bin"), bytes).unwrap();
    let st = bake_status(&dir, None).unwrap();
    assert!(st.to_string().contains("input hash a\u{e9}"), "{st}");
    let e = merge_dir(&floor_and_box(), &dir).unwrap_err();
    assert!(
        matches!(
            &e,
            BakeError::Merge(lamplight::bake::MergeError::OtherInputs { .. })
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("other inputs"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

// ---- defaults that fit a scene from another tool ------------------------------------

/// A Cornell box as another tool would write it: millimetres (556 x 549 x 559), no
/// lamplight extras, a punctual light, an emissive ceiling quad.
fn write_mm_cornell(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    // Each quad: four corners; its front faces the room's inside.
    let room = Vec3::new(278.0, 274.4, 279.6);
    let quad = |c: [[f32; 3]; 4], inward_to: Vec3| -> ([[f32; 3]; 4], [f32; 3]) {
        let v: Vec<Vec3> = c.iter().map(|&p| Vec3::from(p)).collect();
        let mut n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
        let centre = (v[0] + v[1] + v[2] + v[3]) / 4.0;
        let mut c = c;
        if n.dot(inward_to - centre) < 0.0 {
            c.reverse();
            n = -n;
        }
        (c, n.to_array())
    };
    let mut nodes = Vec::new();
    // The walls, the ceiling and the lamp: corners, a point their front faces, material.
    #[rustfmt::skip]
    let walls: [(&str, [[f32; 3]; 4], Vec3, usize); 6] = [
        ("floor", [[552.8, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 559.2], [549.6, 0.0, 559.2]], room, 0),
        ("ceiling", [[556.0, 548.8, 0.0], [556.0, 548.8, 559.2], [0.0, 548.8, 559.2], [0.0, 548.8, 0.0]], room, 0),
        ("back", [[549.6, 0.0, 559.2], [0.0, 0.0, 559.2], [0.0, 548.8, 559.2], [556.0, 548.8, 559.2]], room, 0),
        ("green", [[0.0, 0.0, 559.2], [0.0, 0.0, 0.0], [0.0, 548.8, 0.0], [0.0, 548.8, 559.2]], room, 1),
        ("red", [[552.8, 0.0, 0.0], [549.6, 0.0, 559.2], [556.0, 548.8, 559.2], [556.0, 548.8, 0.0]], room, 2),
        ("lamp", [[343.0, 548.3, 227.0], [343.0, 548.3, 332.0], [213.0, 548.3, 332.0], [213.0, 548.3, 227.0]], Vec3::new(278.0, 0.0, 279.0), 3),
    ];
    let mut quads: Vec<(&str, Vec<([[f32; 3]; 4], [f32; 3])>, usize)> = walls
        .into_iter()
        .map(|(name, c, inward, material)| (name, vec![quad(c, inward)], material))
        .collect();
    // Two blocks as boxes (faces front outward: "inward" to a point far outside).
    for (name, lo, hi) in [
        (
            "short",
            Vec3::new(82.0, 0.0, 65.0),
            Vec3::new(290.0, 165.0, 272.0),
        ),
        (
            "tall",
            Vec3::new(265.0, 0.0, 247.0),
            Vec3::new(472.0, 330.0, 456.0),
        ),
    ] {
        let c = (lo + hi) / 2.0;
        let p = |x: f32, y: f32, z: f32| [x, y, z];
        let faces = [
            [
                p(lo.x, hi.y, lo.z),
                p(hi.x, hi.y, lo.z),
                p(hi.x, hi.y, hi.z),
                p(lo.x, hi.y, hi.z),
            ],
            [
                p(lo.x, lo.y, lo.z),
                p(hi.x, lo.y, lo.z),
                p(hi.x, hi.y, lo.z),
                p(lo.x, hi.y, lo.z),
            ],
            [
                p(lo.x, lo.y, hi.z),
                p(hi.x, lo.y, hi.z),
                p(hi.x, hi.y, hi.z),
                p(lo.x, hi.y, hi.z),
            ],
            [
                p(lo.x, lo.y, lo.z),
                p(lo.x, lo.y, hi.z),
                p(lo.x, hi.y, hi.z),
                p(lo.x, hi.y, lo.z),
            ],
            [
                p(hi.x, lo.y, lo.z),
                p(hi.x, lo.y, hi.z),
                p(hi.x, hi.y, hi.z),
                p(hi.x, hi.y, lo.z),
            ],
        ];
        let qs = faces
            .iter()
            .map(|f| {
                let centre = (Vec3::from(f[0]) + Vec3::from(f[2])) / 2.0;
                quad(*f, centre + (centre - c) * 10.0)
            })
            .collect();
        quads.push((name, qs, 0));
    }
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut meshes = Vec::new();
    for (name, qs, material) in &quads {
        let mut pos = Vec::new();
        let mut nrm = Vec::new();
        let mut idx: Vec<u16> = Vec::new();
        for (c, n) in qs {
            let b = (pos.len()) as u16;
            pos.extend_from_slice(c);
            nrm.extend_from_slice(&[*n; 4]);
            idx.extend_from_slice(&[b, b + 1, b + 2, b, b + 2, b + 3]);
        }
        let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
        for p in &pos {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let mut view = |bytes: &[u8], target: u32| {
            while bin.len() % 4 != 0 {
                bin.push(0);
            }
            views.push(serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target}));
            bin.extend_from_slice(bytes);
            views.len() - 1
        };
        let pv = view(bytemuck::cast_slice(pos.as_flattened()), 34962);
        let nv = view(bytemuck::cast_slice(nrm.as_flattened()), 34962);
        let iv = view(bytemuck::cast_slice(&idx), 34963);
        let a = accessors.len();
        accessors.push(serde_json::json!({"bufferView": pv, "componentType": 5126, "count": pos.len(), "type": "VEC3", "min": lo, "max": hi}));
        accessors.push(serde_json::json!({"bufferView": nv, "componentType": 5126, "count": nrm.len(), "type": "VEC3"}));
        accessors.push(serde_json::json!({"bufferView": iv, "componentType": 5123, "count": idx.len(), "type": "SCALAR"}));
        meshes.push(serde_json::json!({"name": name, "primitives": [{"attributes": {"POSITION": a, "NORMAL": a + 1}, "indices": a + 2, "material": material}]}));
        nodes.push(serde_json::json!({"name": name, "mesh": meshes.len() - 1}));
    }
    nodes.push(
        serde_json::json!({"name": "bulb", "translation": [278.0, 500.0, 279.0],
        "extensions": {"KHR_lights_punctual": {"light": 0}}}),
    );
    std::fs::write(dir.join("cornell_mm.bin"), &bin).unwrap();
    let mat = |c: [f32; 3]| serde_json::json!({"pbrMetallicRoughness": {"baseColorFactor": [c[0], c[1], c[2], 1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0}});
    let mut lamp = mat([0.78, 0.78, 0.78]);
    lamp["emissiveFactor"] = serde_json::json!([1.0, 0.7, 0.25]);
    let gltf = serde_json::json!({
        "asset": {"version": "2.0", "generator": "some other tool"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 40000.0, "color": [1.0, 0.9, 0.8]}]}},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [mat([0.725, 0.71, 0.68]), mat([0.14, 0.45, 0.091]), mat([0.63, 0.065, 0.05]), lamp],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"uri": "cornell_mm.bin", "byteLength": bin.len()}],
    });
    let path = dir.join("cornell_mm.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&gltf).unwrap()).unwrap();
    path
}

fn bin() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_lamplight"));
    c.env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("LAMPLIGHT_BAKE_SHARES");
    c
}

fn run(c: &mut std::process::Command) -> (bool, String) {
    let o = c.output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr),
    )
}

#[test]
fn a_millimetre_cornell_box_without_extras_bakes_with_the_defaults() {
    let dir = tmp("mm");
    let path = write_mm_cornell(&dir);
    let scene = lamplight::scene::load_gltf(&path).unwrap();
    assert_eq!(scene.instances.len(), 8);
    assert!(scene.static_instances.is_empty() && scene.baked_lights.is_empty());
    // What a new user met before: 8 texels per unit is far over the limit ...
    let eight = BakeSettings {
        texels_per_unit: 8.0,
        statics: Selection::All,
        ..Default::default()
    };
    let e = lamplight::bake::bake(&scene, &eight, false).unwrap_err();
    assert!(matches!(e, BakeError::TooManyTexels { .. }), "{e}");
    // ... and `extras` finds nothing static.
    let extras = BakeSettings {
        texels_per_unit: 0.1,
        ..Default::default()
    };
    assert!(matches!(
        lamplight::bake::bake(&scene, &extras, false),
        Err(BakeError::NoStaticInstances { .. })
    ));
    // Now the density follows a texel budget over the surface (~1.9 m² in mm²).
    let auto = BakeSettings {
        statics: Selection::Auto,
        lights: Selection::Auto,
        ..Default::default()
    };
    let tpu = texels_per_unit_for_budget(&scene, &auto, 1 << 20).unwrap();
    assert!((0.5..1.0).contains(&tpu), "{tpu} texels per mm");
    assert_eq!(
        tpu.to_string().len() <= 5,
        true,
        "{tpu} is not three digits"
    );
    let (resolved, notes) = auto.resolve(&scene);
    assert_eq!(
        (resolved.statics, resolved.lights),
        (Selection::All, Selection::All)
    );
    assert!(
        notes
            .iter()
            .any(|n| n.contains("all 8 instance(s)") && n.contains("floor")),
        "{notes:?}"
    );
    assert!(notes.iter().any(|n| n.contains("bulb")), "{notes:?}");
    // A scene that carries extras is left to them, with no note.
    let mut marked = scene.clone();
    marked.static_instances = vec![0];
    let (r, notes) = auto.resolve(&marked);
    assert_eq!(r.statics, Selection::Extras);
    assert!(notes.is_empty());
    assert!(texels_per_unit_for_budget(&scene, &auto, 0).is_err());

    // The command with no flags but cheap sampling: it bakes, and says what it chose.
    let out = dir.join("bake");
    let (ok, text) = run(bin()
        .args(["bake"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .args([
            "--samples",
            "1",
            "--bounces",
            "0",
            "--quiet",
            "--texel-budget",
            "200000",
        ]));
    assert!(ok, "{text}");
    assert!(text.contains("no node carries lamplight's extras: baking all 8 instance(s) as static (floor, ceiling, back"), "{text}");
    assert!(text.contains("baking all 1 light(s) (bulb)"), "{text}");
    assert!(
        text.contains("texels per unit, for a budget of 200000"),
        "{text}"
    );
    let maps = Lightmaps::load(&out).unwrap();
    let texels = maps.manifest.figures.texels;
    assert!(
        (180_000..=240_000).contains(&texels),
        "{texels} texels for a budget of 200000"
    );
    assert_eq!(maps.manifest.instances.len(), 8);
    assert_eq!(maps.manifest.baked_lights, vec![0]);
    assert_eq!(maps.manifest.settings.statics, "all");
    // Lit: the floor under the bulb is not black.
    assert!(
        maps.atlases
            .iter()
            .any(|a| a.pixels.iter().any(|p| p[0] > 0.01))
    );
    // The same command again is up to date (the chosen density is reproducible).
    let (ok, text) = run(bin()
        .args(["bake"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .args([
            "--samples",
            "1",
            "--bounces",
            "0",
            "--quiet",
            "--texel-budget",
            "200000",
        ]));
    assert!(ok && text.contains("up to date"), "{text}");
    // Both overrides at once is an error, as is a zero budget.
    let (ok, text) = run(bin()
        .args(["bake"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .args(["--texels-per-unit", "1", "--texel-budget", "10"]));
    assert!(!ok && text.contains("cannot be used with"), "{text}");
    let (ok, text) = run(bin()
        .args(["bake"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .args(["--texel-budget", "0"]));
    assert!(!ok && text.contains("texel budget 0"), "{text}");
    // --static extras keeps the old, explicit refusal.
    let (ok, text) = run(bin()
        .args(["bake"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .args(["--static", "extras"]));
    assert!(!ok && text.contains("lamplight_static"), "{text}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn tile_auto_status_and_merge_from_the_command_line() {
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/scenes/cornell_box.gltf"
    );
    let (single, farm) = (tmp("cli-single"), tmp("cli-farm"));
    let flags = [
        "--texels-per-unit",
        "24",
        "--samples",
        "4",
        "--bounces",
        "1",
        "--quiet",
    ];
    let (ok, text) = run(bin()
        .args(["bake", scene, "--out"])
        .arg(&single)
        .args(flags));
    assert!(ok, "{text}");
    // Outside a scheduler, --tile auto says what it looked for.
    let (ok, text) = run(bin()
        .args(["bake", scene, "--out"])
        .arg(&farm)
        .args(flags)
        .args(["--tile", "auto"]));
    assert!(
        !ok && text.contains("SLURM_ARRAY_TASK_ID") && text.contains("JOB_COMPLETION_INDEX"),
        "{text}"
    );
    // A Kubernetes Indexed Job pod, the count from LAMPLIGHT_BAKE_SHARES.
    let (ok, text) = run(bin()
        .args(["bake", scene, "--out"])
        .arg(&farm)
        .args(flags)
        .args(["--tile", "auto"])
        .env("JOB_COMPLETION_INDEX", "1")
        .env("LAMPLIGHT_BAKE_SHARES", "2"));
    assert!(
        ok && text.contains("share 1/2 from the environment (Kubernetes"),
        "{text}"
    );
    let (ok, text) = run(bin().args(["bake-status"]).arg(&farm));
    assert!(
        ok && text.contains("done     1/2") && text.contains("0/2: not started"),
        "{text}"
    );
    let (ok, _) = run(bin().args(["bake-status"]).arg(&farm).arg("--check"));
    assert!(!ok);
    let (ok, text) = run(bin().args(["bake-merge", scene, "--out"]).arg(&farm));
    assert!(!ok && text.contains("missing shares 0/2"), "{text}");
    assert_nothing_merged(&farm);
    // A Slurm array task, the count from the array.
    let (ok, text) = run(bin()
        .args(["bake", scene, "--out"])
        .arg(&farm)
        .args(flags)
        .args(["--tile", "auto"])
        .env("SLURM_ARRAY_TASK_ID", "0")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .env("SLURM_ARRAY_TASK_MIN", "0")
        .env("SLURM_ARRAY_TASK_MAX", "1")
        .env("SLURM_ARRAY_JOB_ID", "41"));
    assert!(
        ok && text.contains("share 0/2 from the environment (Slurm array job 41, task 0)"),
        "{text}"
    );
    let (ok, text) = run(bin()
        .args(["bake-status"])
        .arg(&farm)
        .args(["--check", "--scene", scene]));
    assert!(ok && text.contains("ready for bake-merge"), "{text}");
    let (ok, text) = run(bin().args(["bake-merge", scene, "--out"]).arg(&farm));
    assert!(ok && text.contains("merged"), "{text}");
    let a = Lightmaps::load(&single).unwrap();
    let b = Lightmaps::load(&farm).unwrap();
    assert_eq!(a.manifest.atlases, b.manifest.atlases);
    for e in &a.manifest.atlases {
        assert_eq!(
            std::fs::read(single.join(&e.file)).unwrap(),
            std::fs::read(farm.join(&e.file)).unwrap()
        );
    }
    // --shares without --tile, and contradicting --tile, are errors.
    let (ok, _) = run(bin()
        .args(["bake", scene, "--out"])
        .arg(&farm)
        .args(["--shares", "2"]));
    assert!(!ok);
    let (ok, text) = run(bin()
        .args(["bake", scene, "--out"])
        .arg(&farm)
        .args(["--tile", "0/2", "--shares", "3"]));
    assert!(!ok && text.contains("contradicts"), "{text}");
    for d in [single, farm] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

fn floor_and_box() -> Scene {
    two_boxes(Material::default())
}
