//! glTF import: documents built in memory, error cases, and the shared arena scenes.

use glam::{Mat4, Quat, Vec3};
use lamplight::scene::{
    Assets, LightKind, Material, MaterialId, Scene, SceneError, TextureId, default_range,
    load_gltf, load_gltf_slice,
};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = (chunk[0] as u32) << 16
            | (*chunk.get(1).unwrap_or(&0) as u32) << 8
            | *chunk.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k)) as usize & 63] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn data_uri(mime: &str, bytes: &[u8]) -> String {
    format!("data:{mime};base64,{}", base64(bytes))
}

/// Collects binary data into one buffer and writes the buffer views and accessors for it.
#[derive(Default)]
struct Builder {
    blob: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Builder {
    fn view(&mut self, bytes: &[u8]) -> usize {
        while !self.blob.len().is_multiple_of(4) {
            self.blob.push(0);
        }
        self.views
            .push(json!({"buffer": 0, "byteOffset": self.blob.len(), "byteLength": bytes.len()}));
        self.blob.extend_from_slice(bytes);
        self.views.len() - 1
    }

    fn accessor(&mut self, accessor: Value) -> usize {
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    fn vec3(&mut self, data: &[[f32; 3]]) -> usize {
        let view = self.view(
            &data
                .iter()
                .flatten()
                .flat_map(|f| f.to_le_bytes())
                .collect::<Vec<_>>(),
        );
        let lo: Vec<f32> = (0..3)
            .map(|i| data.iter().map(|p| p[i]).fold(f32::INFINITY, f32::min))
            .collect();
        let hi: Vec<f32> = (0..3)
            .map(|i| data.iter().map(|p| p[i]).fold(f32::NEG_INFINITY, f32::max))
            .collect();
        let (lo, hi) = if data.iter().flatten().all(|c| c.is_finite()) {
            (json!(lo), json!(hi))
        } else {
            (json!([0, 0, 0]), json!([0, 0, 0]))
        };
        self.accessor(json!({"bufferView": view, "componentType": 5126, "count": data.len(), "type": "VEC3", "min": lo, "max": hi}))
    }

    fn vec2(&mut self, data: &[[f32; 2]]) -> usize {
        let view = self.view(
            &data
                .iter()
                .flatten()
                .flat_map(|f| f.to_le_bytes())
                .collect::<Vec<_>>(),
        );
        self.accessor(
            json!({"bufferView": view, "componentType": 5126, "count": data.len(), "type": "VEC2"}),
        )
    }

    fn indices(&mut self, data: &[u32]) -> usize {
        let view = self.view(
            &data
                .iter()
                .flat_map(|i| i.to_le_bytes())
                .collect::<Vec<_>>(),
        );
        self.accessor(json!({"bufferView": view, "componentType": 5125, "count": data.len(), "type": "SCALAR"}))
    }

    /// The document without its buffer: `extra`'s keys are merged in.
    fn root(&self, extra: Value) -> Value {
        let mut doc = json!({"asset": {"version": "2.0"}, "bufferViews": self.views, "accessors": self.accessors});
        if let (Some(doc), Value::Object(extra)) = (doc.as_object_mut(), extra) {
            doc.extend(extra);
        }
        doc
    }

    /// A self-contained `.gltf` with the buffer as a data URI.
    fn gltf(&self, extra: Value) -> Value {
        let mut doc = self.root(extra);
        doc["buffers"] = json!([{"byteLength": self.blob.len(), "uri": data_uri("application/octet-stream", &self.blob)}]);
        doc
    }

    /// A `.glb` with the buffer in its binary chunk.
    fn glb(&self, extra: Value) -> Vec<u8> {
        let mut doc = self.root(extra);
        doc["buffers"] = json!([{"byteLength": self.blob.len()}]);
        glb(&serde_json::to_vec(&doc).unwrap(), Some(&self.blob))
    }
}

fn glb(json: &[u8], bin: Option<&[u8]>) -> Vec<u8> {
    let chunk = |ty: &[u8], data: &[u8], pad: u8| {
        let mut c = Vec::new();
        let len = data.len().next_multiple_of(4);
        c.extend((len as u32).to_le_bytes());
        c.extend_from_slice(ty);
        c.extend_from_slice(data);
        c.resize(8 + len, pad);
        c
    };
    let mut body = chunk(b"JSON", json, b' ');
    if let Some(bin) = bin {
        body.extend(chunk(b"BIN\0", bin, 0));
    }
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend(((12 + body.len()) as u32).to_le_bytes());
    out.extend(body);
    out
}

fn load(doc: &Value) -> Result<Scene, SceneError> {
    load_gltf_slice(&serde_json::to_vec(doc).unwrap(), None)
}

fn load_err(doc: &Value) -> SceneError {
    match load(doc) {
        Ok(_) => panic!("expected an error for {doc}"),
        Err(e) => e,
    }
}

/// A unit quad in the XZ plane facing +Y, without normals.
fn plane(b: &mut Builder) -> Value {
    let pos = b.vec3(&[
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, 0.0],
    ]);
    let idx = b.indices(&[0, 1, 3, 1, 2, 3]);
    json!({"attributes": {"POSITION": pos}, "indices": idx})
}

fn one_mesh_doc(primitive: Value) -> Value {
    json!({"meshes": [{"primitives": [primitive]}], "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0})
}

fn approx_mat(a: &Mat4, b: &Mat4, eps: f32) -> bool {
    a.to_cols_array()
        .iter()
        .zip(b.to_cols_array())
        .all(|(x, y)| (x - y).abs() <= eps)
}

fn arena_path(lights: usize) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/arena_{lights}.gltf"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lamplight-gltf-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn indexed_mesh_with_normals_and_uvs() {
    let mut b = Builder::default();
    let pos = b.vec3(&[
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ]);
    let nrm = b.vec3(&[[0.0, 0.0, 1.0]; 4]);
    let uv = b.vec2(&[[0.0, 1.0], [1.0, 1.0], [0.0, 0.0], [1.0, 0.0]]);
    let idx = b.indices(&[0, 1, 2, 2, 1, 3]);
    let doc = b.gltf(one_mesh_doc(
        json!({"attributes": {"POSITION": pos, "NORMAL": nrm, "TEXCOORD_0": uv}, "indices": idx}),
    ));
    let scene = load(&doc).unwrap();
    assert_eq!(scene.assets.meshes.len(), 1);
    let mesh = &scene.assets.meshes[0];
    assert_eq!(mesh.indices, [0, 1, 2, 2, 1, 3]);
    assert_eq!(mesh.positions[3], [1.0, 1.0, 0.0]);
    assert_eq!(mesh.normals, vec![[0.0, 0.0, 1.0]; 4]);
    assert_eq!(mesh.uvs[1], [1.0, 1.0]);
    assert_eq!(mesh.bounds.max, Vec3::new(1.0, 1.0, 0.0));
    assert_eq!(scene.instances.len(), 1);
    assert_eq!(scene.instances[0].world, Mat4::IDENTITY);
    // No material in the file: exactly one default material is added.
    assert_eq!(scene.assets.materials, vec![Material::default()]);
    assert_eq!(scene.instances[0].material, MaterialId(0));
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
}

#[test]
fn non_indexed_mesh_gets_sequential_indices() {
    let mut b = Builder::default();
    let pos = b.vec3(&[
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
        [3.0, 0.0, 0.0],
        [2.0, 1.0, 0.0],
    ]);
    let doc = b.gltf(one_mesh_doc(json!({"attributes": {"POSITION": pos}})));
    let scene = load(&doc).unwrap();
    assert_eq!(scene.assets.meshes[0].indices, [0, 1, 2, 3, 4, 5]);
}

#[test]
fn missing_normals_are_generated() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let doc = b.gltf(one_mesh_doc(prim));
    let scene = load(&doc).unwrap();
    for n in &scene.assets.meshes[0].normals {
        assert!((Vec3::from(*n) - Vec3::Y).length() < 1e-6, "{n:?}");
    }
    assert_eq!(scene.assets.meshes[0].uvs, vec![[0.0, 0.0]; 4]);
}

#[test]
fn node_hierarchy_composes_parent_and_child() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let rot = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let matrix = Mat4::from_translation(Vec3::new(0.0, 5.0, 0.0)) * Mat4::from_rotation_x(0.3);
    let doc = b.gltf(json!({
        "meshes": [{"primitives": [prim]}],
        "nodes": [
            {"name": "parent", "translation": [1.0, 2.0, 3.0], "rotation": rot.to_array(), "scale": [2.0, 2.0, 2.0], "children": [1]},
            {"name": "child", "translation": [0.0, 0.0, -1.0], "mesh": 0, "children": [2]},
            {"name": "grandchild", "matrix": matrix.to_cols_array(), "mesh": 0},
            {"name": "not in the scene", "mesh": 0}
        ],
        "scenes": [{"nodes": [3]}, {"nodes": [0]}],
        "scene": 1
    }));
    let scene = load(&doc).unwrap();
    let parent =
        Mat4::from_scale_rotation_translation(Vec3::splat(2.0), rot, Vec3::new(1.0, 2.0, 3.0));
    let child = parent * Mat4::from_translation(Vec3::new(0.0, 0.0, -1.0));
    let grandchild = child * matrix;
    assert_eq!(scene.nodes.len(), 3);
    assert_eq!(
        scene
            .nodes
            .iter()
            .map(|n| n.name.as_str())
            .collect::<Vec<_>>(),
        ["parent", "child", "grandchild"]
    );
    assert_eq!(
        scene.nodes.iter().map(|n| n.parent).collect::<Vec<_>>(),
        [None, Some(0), Some(1)]
    );
    assert!(approx_mat(
        &scene.nodes[1].local,
        &Mat4::from_translation(Vec3::new(0.0, 0.0, -1.0)),
        1e-6
    ));
    assert!(approx_mat(&scene.nodes[1].world, &child, 1e-5));
    assert!(approx_mat(&scene.nodes[2].world, &grandchild, 1e-5));
    assert_eq!(scene.instances.len(), 2);
    assert_eq!(scene.instances[0].world, scene.nodes[1].world);
    assert_eq!(scene.instances[1].world, scene.nodes[2].world);
    assert!(
        scene.instances[0]
            .world
            .transform_point3(Vec3::ZERO)
            .abs_diff_eq(Vec3::new(-1.0, 2.0, 3.0), 1e-5)
    );
}

#[test]
fn without_scenes_every_root_node_is_used() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let doc = b.gltf(json!({
        "meshes": [{"primitives": [prim]}],
        "nodes": [{"mesh": 0, "children": [1]}, {"mesh": 0, "translation": [1.0, 0.0, 0.0]}, {"mesh": 0, "translation": [5.0, 0.0, 0.0]}]
    }));
    let scene = load(&doc).unwrap();
    assert_eq!(scene.nodes.len(), 3);
    assert_eq!(scene.nodes[2].parent, None);
    assert_eq!(scene.instances.len(), 3);
}

#[test]
fn node_cycle_terminates_with_a_warning() {
    let doc = json!({"asset": {"version": "2.0"}, "nodes": [{"children": [1]}, {"children": [0, 1]}], "scenes": [{"nodes": [0, 1]}]});
    let scene = load(&doc).unwrap();
    assert_eq!(scene.nodes.len(), 2);
    assert!(!scene.warnings.is_empty());
}

fn lights_doc(lights: Value, nodes: Value) -> Value {
    json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensionsRequired": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": lights}},
        "nodes": nodes,
    })
}

#[test]
fn point_lights_with_and_without_range() {
    let doc = lights_doc(
        json!([{"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 20.0, "range": 5.0, "extras": {"radius": 0.05}}, {"type": "point", "intensity": 7.0}]),
        json!([
            {"name": "a", "translation": [1.0, 2.0, 3.0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"translation": [-1.0, 0.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 1}}}
        ]),
    );
    let scene = load(&doc).unwrap();
    assert_eq!(scene.lights.len(), 2);
    assert_eq!(scene.lights[0].name, "a");
    assert_eq!(
        scene.lights[0].kind,
        LightKind::Point {
            color: Vec3::new(1.0, 0.5, 0.25),
            intensity: 20.0,
            range: 5.0,
            radius: 0.05,
        }
    );
    assert_eq!(
        scene.lights[0].world,
        Mat4::from_translation(Vec3::new(1.0, 2.0, 3.0))
    );
    assert_eq!(
        scene.lights[1].kind,
        LightKind::Point {
            color: Vec3::ONE,
            intensity: 7.0,
            range: default_range(7.0),
            radius: 0.0,
        }
    );
}

#[test]
fn spot_cone_angles_and_directional_light() {
    let doc = lights_doc(
        json!([
            {"type": "spot", "intensity": 3.0, "range": 10.0, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.6}},
            {"type": "spot", "intensity": 3.0, "range": 10.0, "spot": {}},
            {"type": "directional", "color": [1.0, 1.0, 0.9], "intensity": 2.0}
        ]),
        json!([
            {"rotation": Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2).to_array(), "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"extensions": {"KHR_lights_punctual": {"light": 2}}}
        ]),
    );
    let scene = load(&doc).unwrap();
    let LightKind::Spot {
        inner_angle,
        outer_angle,
        range,
        ..
    } = scene.lights[0].kind
    else {
        panic!("{:?}", scene.lights[0])
    };
    assert_eq!((inner_angle, outer_angle, range), (0.2, 0.6, 10.0));
    // Rotated -90 degrees about X, the local -Z axis points down.
    assert!(
        scene.lights[0]
            .world
            .transform_vector3(Vec3::NEG_Z)
            .abs_diff_eq(Vec3::NEG_Y, 1e-6)
    );
    let LightKind::Spot {
        inner_angle,
        outer_angle,
        ..
    } = scene.lights[1].kind
    else {
        panic!("{:?}", scene.lights[1])
    };
    assert_eq!(
        (inner_angle, outer_angle),
        (0.0, std::f32::consts::FRAC_PI_4)
    );
    assert_eq!(
        scene.lights[2].kind,
        LightKind::Directional {
            color: Vec3::new(1.0, 1.0, 0.9),
            illuminance: 2.0
        }
    );
}

#[test]
fn perspective_camera_loads_and_orthographic_is_skipped() {
    let doc = json!({
        "asset": {"version": "2.0"},
        "cameras": [
            {"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.05, "aspectRatio": 1.5, "zfar": 100.0}},
            {"type": "orthographic", "orthographic": {"xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}},
            {"type": "perspective", "name": "infinite", "perspective": {"yfov": 1.0, "znear": 0.5}}
        ],
        "nodes": [
            {"name": "cam", "camera": 0, "translation": [0.0, 1.0, 5.0]},
            {"name": "ortho", "camera": 1},
            {"camera": 2}
        ]
    });
    let scene = load(&doc).unwrap();
    assert_eq!(scene.cameras.len(), 2);
    let cam = &scene.cameras[0];
    assert_eq!(
        (cam.name.as_str(), cam.yfov, cam.znear, cam.aspect),
        ("cam", 0.8, 0.05, Some(1.5))
    );
    assert_eq!(cam.world, Mat4::from_translation(Vec3::new(0.0, 1.0, 5.0)));
    assert_eq!(
        (scene.cameras[1].name.as_str(), scene.cameras[1].aspect),
        ("infinite", None)
    );
    assert_eq!(scene.camera().yfov, 0.8);
    assert_eq!(scene.warnings.len(), 1);
    assert!(
        scene.warnings[0].contains("orthographic") && scene.warnings[0].contains("ortho"),
        "{:?}",
        scene.warnings
    );
}

const PIXELS: [[u8; 4]; 4] = [
    [255, 0, 0, 255],
    [0, 255, 0, 255],
    [0, 0, 255, 255],
    [255, 255, 255, 128],
];

fn png_2x2() -> Vec<u8> {
    let img = image::RgbaImage::from_fn(2, 2, |x, y| image::Rgba(PIXELS[(y * 2 + x) as usize]));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

fn textured_materials(image: Value) -> Value {
    json!({
        "asset": {"version": "2.0"},
        "images": [image],
        "textures": [{"source": 0}, {"source": 0}],
        "materials": [
            {"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [1.0, 0.5, 0.5, 1.0], "baseColorTexture": {"index": 0}, "metallicFactor": 0.25, "roughnessFactor": 0.75}},
            {"name": "glow", "pbrMetallicRoughness": {"baseColorTexture": {"index": 1}}, "emissiveFactor": [1.0, 0.5, 0.0],
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}}}
        ],
        "extensionsUsed": ["KHR_materials_emissive_strength"],
        "extensionsRequired": ["KHR_materials_emissive_strength"]
    })
}

fn check_textured(scene: &Scene) {
    assert_eq!(
        scene.assets.textures.len(),
        1,
        "both materials share one texture"
    );
    let tex = &scene.assets.textures[0];
    assert_eq!((tex.width, tex.height), (2, 2));
    assert_eq!(tex.rgba8, PIXELS.concat());
    let m = &scene.assets.materials;
    assert_eq!(
        (
            m[0].name.as_str(),
            m[0].base_color,
            m[0].metallic,
            m[0].roughness
        ),
        ("red", [1.0, 0.5, 0.5, 1.0], 0.25, 0.75)
    );
    assert_eq!(
        (
            m[0].base_color_texture.map(|t| t.texture),
            m[1].base_color_texture.map(|t| t.texture)
        ),
        (Some(TextureId(0)), Some(TextureId(0)))
    );
    assert_eq!(
        (m[1].base_color, m[1].metallic, m[1].roughness),
        ([1.0; 4], 1.0, 1.0),
        "glTF defaults"
    );
    assert_eq!(m[1].emissive, [4.0, 2.0, 0.0]);
}

#[test]
fn base_color_texture_from_data_uri() {
    let doc = textured_materials(json!({"uri": data_uri("image/png", &png_2x2())}));
    let scene = load(&doc).unwrap();
    check_textured(&scene);
    assert_eq!(scene.assets.materials.len(), 2);
}

#[test]
fn glb_round_trip_matches_gltf() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let png = b.view(&png_2x2());
    let mut extra = textured_materials(json!({"bufferView": png, "mimeType": "image/png"}));
    let mut prim1 = prim.clone();
    prim1["material"] = json!(1);
    extra["meshes"] = json!([{"primitives": [prim, prim1]}]);
    extra["nodes"] = json!([{"mesh": 0, "translation": [0.0, 1.0, 0.0]}]);
    let glb_bytes = b.glb(extra.clone());
    let from_glb = load_gltf_slice(&glb_bytes, None).unwrap();
    let from_gltf = load(&b.gltf(extra)).unwrap();
    check_textured(&from_glb);
    for scene in [&from_glb, &from_gltf] {
        assert_eq!(scene.assets.meshes.len(), 2, "one mesh per primitive");
        assert_eq!(scene.instances.len(), 2);
        assert_eq!(
            scene.assets.materials.len(),
            3,
            "two from the file plus one default"
        );
        assert_eq!(scene.assets.materials[2], Material::default());
        assert_eq!(
            (scene.instances[0].material, scene.instances[1].material),
            (MaterialId(2), MaterialId(1))
        );
    }
    assert_eq!(
        from_glb.assets.meshes[0].positions,
        from_gltf.assets.meshes[0].positions
    );
    assert_eq!(
        from_glb.assets.meshes[1].indices,
        from_gltf.assets.meshes[1].indices
    );
    assert_eq!(from_glb.instances[1].world, from_gltf.instances[1].world);

    // Written to disk and loaded by path.
    let dir = temp_dir("glb");
    let path = dir.join("scene.glb");
    std::fs::write(&path, &glb_bytes).unwrap();
    assert_eq!(load_gltf(&path).unwrap().instances.len(), 2);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn external_buffer_and_image_files() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let mut doc = b.root(json!({"meshes": [{"primitives": [prim]}], "nodes": [{"mesh": 0}]}));
    doc["buffers"] = json!([{"byteLength": b.blob.len(), "uri": "geo%20data.bin"}]);
    doc["images"] = json!([{"uri": "tex.png"}]);
    doc["textures"] = json!([{"source": 0}]);
    doc["materials"] = json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
    let dir = temp_dir("external");
    std::fs::write(dir.join("geo data.bin"), &b.blob).unwrap();
    std::fs::write(dir.join("tex.png"), png_2x2()).unwrap();
    let path = dir.join("scene.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = load_gltf(&path).unwrap();
    assert_eq!(scene.assets.meshes[0].positions.len(), 4);
    assert_eq!(scene.assets.textures[0].rgba8, PIXELS.concat());

    // Without a base directory the relative buffer cannot be found.
    let err = load_gltf_slice(&serde_json::to_vec(&doc).unwrap(), None).unwrap_err();
    assert!(
        matches!(err, SceneError::MissingBuffer { index: 0, .. }),
        "{err:?}"
    );

    // The buffer file removed.
    std::fs::remove_file(dir.join("geo data.bin")).unwrap();
    let err = load_gltf(&path).unwrap_err();
    let SceneError::MissingBuffer { index, uri, .. } = &err else {
        panic!("{err:?}")
    };
    assert_eq!((*index, uri.as_str()), (0, "geo%20data.bin"));
    assert!(
        err.to_string().contains("buffer 0") && err.to_string().contains("geo%20data.bin"),
        "{err}"
    );

    // The scene file itself missing.
    let err = load_gltf(&dir.join("nope.gltf")).unwrap_err();
    assert!(
        matches!(err, SceneError::Io { .. }) && err.to_string().contains("nope.gltf"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn missing_image_file_is_an_image_error() {
    let mut doc = textured_materials(json!({"uri": "absent.png"}));
    doc["extensionsRequired"] = json!([]);
    let dir = temp_dir("image");
    let err = load_gltf_slice(&serde_json::to_vec(&doc).unwrap(), Some(&dir)).unwrap_err();
    assert!(
        matches!(err, SceneError::Image { index: 0, .. }) && err.to_string().contains("absent.png"),
        "{err}"
    );
    let mut doc = textured_materials(json!({"uri": data_uri("image/png", b"not a png")}));
    doc["extensionsRequired"] = json!([]);
    let err = load_err(&doc);
    assert!(
        matches!(err, SceneError::Image { index: 0, .. }) && err.to_string().contains("image 0"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn zero_meshes_is_an_empty_scene() {
    let scene = load(&json!({"asset": {"version": "2.0"}})).unwrap();
    assert!(
        scene.instances.is_empty() && scene.nodes.is_empty() && scene.assets.materials.is_empty()
    );
    let scene = load(&json!({"asset": {"version": "2.0"}, "scenes": [{"nodes": []}]})).unwrap();
    assert!(scene.instances.is_empty());
}

#[test]
fn unsupported_required_extension() {
    let doc = json!({"asset": {"version": "2.0"}, "extensionsRequired": ["KHR_lights_punctual", "KHR_draco_mesh_compression"]});
    let err = load_err(&doc);
    assert!(
        matches!(&err, SceneError::UnsupportedRequiredExtension(name) if name == "KHR_draco_mesh_compression"),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("KHR_draco_mesh_compression"),
        "{err}"
    );
    // Merely used (not required) extensions are fine.
    load(&json!({"asset": {"version": "2.0"}, "extensionsUsed": ["KHR_draco_mesh_compression"]}))
        .unwrap();
}

#[test]
fn unsupported_version() {
    let err = load_err(&json!({"asset": {"version": "1.0"}}));
    assert!(
        matches!(err, SceneError::UnsupportedVersion(_)) && err.to_string().contains("1.0"),
        "{err}"
    );
}

#[test]
fn buffer_shorter_than_accessor() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let mut doc = b.gltf(one_mesh_doc(prim));
    doc["accessors"][0]["count"] = json!(5); // four positions in the view
    let err = load_err(&doc);
    let SceneError::BufferTooShort {
        what,
        needed,
        available,
    } = &err
    else {
        panic!("{err:?}")
    };
    assert_eq!((*needed, *available), (60, 48));
    assert!(what.contains("accessor 0"), "{what}");
    assert!(
        err.to_string().contains("accessor 0") && err.to_string().contains("60"),
        "{err}"
    );

    // A buffer view past the end of its buffer.
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let mut doc = b.gltf(one_mesh_doc(prim));
    doc["bufferViews"][1]["byteLength"] = json!(1000);
    let err = load_err(&doc);
    assert!(
        matches!(&err, SceneError::BufferTooShort { what, .. } if what.contains("buffer view 1")),
        "{err:?}"
    );

    // Buffer data shorter than its declared byteLength.
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let mut doc = b.gltf(one_mesh_doc(prim));
    doc["buffers"][0]["byteLength"] = json!(b.blob.len() + 4);
    let err = load_err(&doc);
    assert!(
        matches!(&err, SceneError::BufferTooShort { what, .. } if what.contains("buffer 0")),
        "{err:?}"
    );
}

#[test]
fn index_out_of_range() {
    let mut b = Builder::default();
    let pos = b.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let idx = b.indices(&[0, 1, 7]);
    let doc = b.gltf(one_mesh_doc(
        json!({"attributes": {"POSITION": pos}, "indices": idx}),
    ));
    let err = load_err(&doc);
    assert!(
        matches!(
            err,
            SceneError::IndexOutOfRange {
                mesh: 0,
                primitive: 0,
                index: 7,
                vertex_count: 3
            }
        ),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("index 7") && err.to_string().contains("3 vertices"),
        "{err}"
    );
}

#[test]
fn nan_position() {
    let mut b = Builder::default();
    let pos = b.vec3(&[[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let doc = b.gltf(one_mesh_doc(json!({"attributes": {"POSITION": pos}})));
    let err = load_err(&doc);
    assert!(
        matches!(
            err,
            SceneError::NonFinitePosition {
                mesh: 0,
                primitive: 0,
                vertex: 1
            }
        ),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("vertex 1") && err.to_string().contains("not finite"),
        "{err}"
    );
}

#[test]
fn unsupported_primitive_mode() {
    let mut b = Builder::default();
    let mut prim = plane(&mut b);
    prim["mode"] = json!(1);
    let doc = b.gltf(one_mesh_doc(prim));
    let err = load_err(&doc);
    assert!(
        matches!(&err, SceneError::UnsupportedPrimitiveMode { mesh: 0, primitive: 0, mode } if mode == "LINES"),
        "{err:?}"
    );
    assert!(err.to_string().contains("LINES"), "{err}");
}

#[test]
fn too_many_materials() {
    let limit = Assets::MAX_MATERIALS;
    let materials: Vec<Value> = (0..limit).map(|_| json!({})).collect();
    // Exactly the limit is fine.
    let scene = load(&json!({"asset": {"version": "2.0"}, "materials": materials})).unwrap();
    assert_eq!(scene.assets.materials.len(), limit);
    // One more, needed by a primitive without a material, is not.
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let mut doc = b.gltf(one_mesh_doc(prim));
    doc["materials"] = json!(materials);
    let err = load_err(&doc);
    assert!(
        matches!(err, SceneError::TooManyMaterials { count, limit: l } if count == limit + 1 && l == limit),
        "{err:?}"
    );
    assert!(
        err.to_string().contains(&(limit + 1).to_string())
            && err.to_string().contains(&limit.to_string()),
        "{err}"
    );
}

#[test]
fn dangling_references_are_typed_errors() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let mut doc = b.gltf(one_mesh_doc(prim));
    doc["nodes"][0]["mesh"] = json!(4);
    let err = load_err(&doc);
    assert!(
        matches!(
            err,
            SceneError::MissingReference {
                kind: "mesh",
                index: 4,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("node 0") && err.to_string().contains("mesh 4"),
        "{err}"
    );

    let mut b = Builder::default();
    let mut prim = plane(&mut b);
    prim["attributes"]["POSITION"] = json!(9);
    let doc = b.gltf(one_mesh_doc(prim));
    assert!(matches!(
        load_err(&doc),
        SceneError::MissingReference {
            kind: "accessor",
            index: 9,
            ..
        }
    ));

    let doc = json!({"asset": {"version": "2.0"}, "nodes": [{"children": [3]}]});
    assert!(matches!(
        load_err(&doc),
        SceneError::MissingReference {
            kind: "node",
            index: 3,
            ..
        }
    ));
}

fn assert_parse_error(bytes: &[u8], what: &str) {
    match load_gltf_slice(bytes, None) {
        Err(SceneError::Parse(msg)) => assert!(!msg.is_empty()),
        other => panic!("{what}: expected a parse error, got {other:?}"),
    }
}

#[test]
fn truncated_gltf_is_a_parse_error() {
    let bytes = std::fs::read(arena_path(64)).unwrap();
    for cut in [
        1,
        2,
        17,
        100,
        1000,
        bytes.len() / 3,
        bytes.len() / 2,
        bytes.len() - 100,
        bytes.len() - 2,
        bytes.len() - 1,
    ] {
        assert_parse_error(&bytes[..cut], &format!("arena_64.gltf cut at {cut}"));
    }
}

#[test]
fn truncated_glb_is_a_parse_error() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let glb_bytes = b.glb(one_mesh_doc(prim));
    load_gltf_slice(&glb_bytes, None).unwrap();
    for cut in 4..glb_bytes.len() {
        assert_parse_error(&glb_bytes[..cut], &format!("GLB cut at {cut}"));
    }
    let err = load_gltf_slice(&glb_bytes[..30], None).unwrap_err();
    assert!(err.to_string().contains("truncated"), "{err}");
}

#[test]
fn empty_and_garbage_files_are_parse_errors() {
    let err = load_gltf_slice(b"", None).unwrap_err();
    assert!(
        matches!(&err, SceneError::Parse(m) if m.contains("empty")),
        "{err:?}"
    );
    assert_parse_error(b"  \n", "whitespace");
    assert_parse_error(b"\x00\x01\x02 this is not json", "garbage");
    assert_parse_error(b"[1, 2, 3]", "JSON that is not a glTF object");
    assert_parse_error(b"{\"asset\": 5}", "wrong field type");
    assert_parse_error(&[b'['; 100_000], "deep nesting");
    let err = load_gltf_slice(b"glTF\x01\x00\x00\x00\x0c\x00\x00\x00", None).unwrap_err();
    assert!(matches!(err, SceneError::UnsupportedVersion(_)), "{err:?}");
}

/// Deterministic mutations of a small document: every one must return, none may panic.
#[test]
fn mutated_documents_never_panic() {
    let mut b = Builder::default();
    let prim = plane(&mut b);
    let uv = b.vec2(&[[0.0; 2]; 4]);
    let mut prim_uv = prim.clone();
    prim_uv["attributes"]["TEXCOORD_0"] = json!(uv);
    let base = one_mesh_doc(prim_uv);
    let gltf = b.gltf(base.clone());
    load(&gltf).unwrap();

    let huge = json!(u64::MAX);
    let edits: Vec<(&str, Value)> = vec![
        ("/accessors/0/count", huge.clone()),
        ("/accessors/0/count", json!(u32::MAX)),
        ("/accessors/0/count", json!(0)),
        ("/accessors/0/byteOffset", huge.clone()),
        ("/accessors/0/byteOffset", json!(47)),
        ("/accessors/0/componentType", json!(5121)),
        ("/accessors/0/componentType", json!(1)),
        ("/accessors/0/type", json!("MAT4")),
        ("/accessors/0/type", json!("VEC9")),
        ("/accessors/0/bufferView", json!(99)),
        ("/accessors/1/componentType", json!(5126)),
        ("/accessors/1/componentType", json!(5122)),
        ("/accessors/1/count", json!(5)),
        ("/accessors/1/count", json!(4)),
        ("/accessors/2/count", json!(3)),
        ("/bufferViews/0/byteStride", json!(1)),
        ("/bufferViews/0/byteStride", json!(252)),
        ("/bufferViews/0/byteStride", huge.clone()),
        ("/bufferViews/0/byteOffset", huge.clone()),
        ("/bufferViews/0/byteLength", huge.clone()),
        ("/bufferViews/0/buffer", json!(3)),
        ("/buffers/0/byteLength", huge.clone()),
        (
            "/buffers/0/uri",
            json!("data:application/octet-stream;base64,@@@@"),
        ),
        ("/buffers/0/uri", json!("data:,")),
        ("/buffers/0/uri", json!("http://example.com/a.bin")),
        ("/meshes/0/primitives/0/mode", json!(77)),
        ("/meshes/0/primitives/0/material", json!(0)),
        ("/meshes/0/primitives/0/indices", json!(0)),
        (
            "/nodes/0/matrix",
            json!([1e38, 0, 0, 0, 0, 1e38, 0, 0, 0, 0, 1e38, 0, 0, 0, 0, 1]),
        ),
        ("/nodes/0/children", json!([0])),
        ("/nodes/0/rotation", json!([0, 0, 0, 0])),
        ("/nodes/0/scale", json!([3.0e38, 3.0e38, 3.0e38])),
        ("/nodes/0/camera", json!(0)),
        ("/scene", json!(5)),
        ("/scenes/0/nodes", json!([0, 0, 0])),
    ];
    for (pointer, value) in edits {
        let mut doc = gltf.clone();
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        let target = doc
            .pointer_mut(parent)
            .unwrap_or_else(|| panic!("{pointer}"));
        match target {
            Value::Object(map) => {
                map.insert(key.to_owned(), value);
            }
            Value::Array(list) => list[key.parse::<usize>().unwrap()] = value,
            _ => panic!("{pointer}"),
        }
        let _ = load(&doc);
    }

    // Sparse accessors: valid substitution, then out-of-range sparse indices.
    let mut sb = Builder::default();
    let pos = sb.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let si = sb.view(&1u32.to_le_bytes());
    let sv = sb.view(
        &[5.0f32, 6.0, 7.0]
            .iter()
            .flat_map(|f| f.to_le_bytes())
            .collect::<Vec<_>>(),
    );
    let mut doc = sb.gltf(one_mesh_doc(json!({"attributes": {"POSITION": pos}})));
    doc["accessors"][0]["sparse"] = json!({"count": 1, "indices": {"bufferView": si, "componentType": 5125}, "values": {"bufferView": sv}});
    assert_eq!(
        load(&doc).unwrap().assets.meshes[0].positions[1],
        [5.0, 6.0, 7.0]
    );
    doc["accessors"][0]["sparse"]["count"] = json!(2);
    assert!(matches!(load_err(&doc), SceneError::BufferTooShort { .. }));
    doc["accessors"][0]["sparse"]["count"] = json!(1);
    let bad_index = sb.view(&9u32.to_le_bytes());
    let mut doc = sb.gltf(one_mesh_doc(json!({"attributes": {"POSITION": pos}})));
    doc["accessors"][0]["sparse"] = json!({"count": 1, "indices": {"bufferView": bad_index, "componentType": 5125}, "values": {"bufferView": sv}});
    assert!(matches!(
        load_err(&doc),
        SceneError::InvalidAccessor { accessor: 0, .. }
    ));

    // Byte-level corruption of a GLB, at a fixed pseudo-random sequence of positions.
    let glb_bytes = b.glb(base);
    let mut state = 0x1234_5678u32;
    let mut next = || {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        state
    };
    for _ in 0..3000 {
        let mut bytes = glb_bytes.clone();
        for _ in 0..1 + next() % 3 {
            let at = next() as usize % bytes.len();
            bytes[at] = (next() >> 24) as u8;
        }
        let _ = load_gltf_slice(&bytes, None);
    }
}

#[test]
fn shared_arena_scenes() {
    for lights in [0, 64, 256] {
        let scene =
            load_gltf(&arena_path(lights)).unwrap_or_else(|e| panic!("arena_{lights}: {e}"));
        assert_eq!(scene.instances.len(), 257, "1 floor + 256 objects");
        assert_eq!(scene.lights.len(), lights);
        for light in &scene.lights {
            let LightKind::Point {
                range, intensity, ..
            } = light.kind
            else {
                panic!("{light:?}")
            };
            assert_eq!((range, intensity), (5.0, 20.0));
        }
        assert_eq!(scene.cameras.len(), 1);
        let cam = scene.camera();
        assert!(
            cam.world
                .w_axis
                .truncate()
                .abs_diff_eq(Vec3::new(0.0, 20.0, 40.0), 1e-5)
        );
        let forward = cam.world.transform_vector3(Vec3::NEG_Z);
        assert!(
            forward.abs_diff_eq(-Vec3::new(0.0, 20.0, 40.0).normalize(), 1e-5),
            "looks at the origin: {forward}"
        );
        assert!((cam.yfov - 60f32.to_radians()).abs() < 1e-6 && cam.znear == 0.1);
        assert_eq!(scene.assets.materials.len(), 8);
        assert_eq!(scene.nodes.len(), 257 + lights + 1);
        assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
        let floor = &scene.assets.meshes[scene.instances[0].mesh.0 as usize];
        assert_eq!(
            (floor.bounds.min, floor.bounds.max),
            (Vec3::new(-32.0, 0.0, -32.0), Vec3::new(32.0, 0.0, 32.0))
        );
    }
}

#[test]
fn lightmap_uvs_bake_and_shadow_flags_come_from_texcoord1_and_extras() {
    let mut b = Builder::default();
    let pos = b.vec3(&[
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, 0.0],
    ]);
    let uv1 = b.vec2(&[[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]);
    let bad_uv1 = b.vec2(&[[0.0, 0.0], [f32::NAN, 1.0], [1.0, 1.0], [1.0, 0.0]]);
    let idx = b.indices(&[0, 1, 3, 1, 2, 3]);
    let mut doc = b.gltf(json!({
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "intensity": 3.0, "extras": {"lamplight_baked": true, "lamplight_shadows": 2048}},
            {"type": "point", "intensity": 3.0, "extras": {"lamplight_shadows": "yes"}},
            {"type": "directional", "intensity": 1.0}
        ]}},
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos, "TEXCOORD_1": uv1}, "indices": idx}]}],
        "nodes": [
            {"mesh": 0, "extras": {"lamplight_static": true}},
            {"mesh": 0},
            {"mesh": 0, "extras": {"lamplight_static": false}},
            {"extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"extensions": {"KHR_lights_punctual": {"light": 2}}, "extras": {"lamplight_baked": true, "lamplight_shadows": true}}
        ],
        "scenes": [{"nodes": [0, 1, 2, 3, 4, 5]}],
        "scene": 0
    }));
    let scene = load(&doc).unwrap();
    assert_eq!(
        scene.assets.meshes[0].uv1.as_deref(),
        Some(&[[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]][..])
    );
    assert_eq!(scene.static_instances, vec![0]);
    assert_eq!(scene.baked_lights, vec![0, 2]);
    assert_eq!(scene.shadow_lights, vec![(0, 2048), (2, 1024)]);
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("lamplight_shadows")),
        "{:?}",
        scene.warnings
    );
    let frame = lamplight::frame::FrameData::from_scene(&scene, 8, 8, Default::default());
    let on: Vec<bool> = frame.lights.iter().map(|l| l.shadows.enabled).collect();
    assert_eq!(on, [true, false, true]);
    doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = json!(bad_uv1);
    let e = load_err(&doc);
    assert!(e.to_string().contains("TEXCOORD_1"), "{e}");
}

// ---- Textured materials (issue #17) ----

fn vec4_accessor(b: &mut Builder, data: &[[f32; 4]]) -> usize {
    let view = b.view(
        &data
            .iter()
            .flatten()
            .flat_map(|f| f.to_le_bytes())
            .collect::<Vec<_>>(),
    );
    b.accessor(
        json!({"bufferView": view, "componentType": 5126, "count": data.len(), "type": "VEC4"}),
    )
}

/// A unit quad in the XY plane facing +Z (normals included) with the given UVs for
/// corners (0,0), (1,0), (1,1), (0,1); `extra` attributes are merged in.
fn quad(b: &mut Builder, uvs: [[f32; 2]; 4], material: Option<usize>, extra: Value) -> Value {
    let pos = b.vec3(&[
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ]);
    let nrm = b.vec3(&[[0.0, 0.0, 1.0]; 4]);
    let uv = b.vec2(&uvs);
    let idx = b.indices(&[0, 1, 2, 0, 2, 3]);
    let mut prim =
        json!({"attributes": {"POSITION": pos, "NORMAL": nrm, "TEXCOORD_0": uv}, "indices": idx});
    if let Value::Object(extra) = extra {
        prim["attributes"].as_object_mut().unwrap().extend(extra);
    }
    if let Some(m) = material {
        prim["material"] = json!(m);
    }
    prim
}

/// The glTF way up: V runs down the image, so the image's top edge is at world +Y.
const UPRIGHT_UVS: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];

/// Every core PBR slot, each texture's UV set and transform, alpha modes,
/// double-sidedness, unlit and emissive strength.
#[test]
fn every_core_material_field_is_imported() {
    use lamplight::scene::{AlphaMode, Sampler, UvTransform};
    let mut b = Builder::default();
    let uv1 = b.vec2(&[[0.5, 0.5]; 4]);
    let prim = quad(&mut b, UPRIGHT_UVS, Some(0), json!({"TEXCOORD_1": uv1}));
    let mut prims = vec![prim.clone()];
    for m in 1..4 {
        let mut p = prim.clone();
        p["material"] = json!(m);
        prims.push(p);
    }
    let t = |index: usize, extra: Value| {
        let mut info = json!({"index": index});
        if let Value::Object(extra) = extra {
            info.as_object_mut().unwrap().extend(extra);
        }
        info
    };
    let tt = |ext: Value| json!({"extensions": {"KHR_texture_transform": ext}});
    let doc = b.gltf(json!({
        "extensionsUsed": ["KHR_texture_transform", "KHR_materials_unlit", "KHR_materials_emissive_strength"],
        "images": [
            {"uri": data_uri("image/png", &png_2x2())},
            {"uri": data_uri("image/png", &png_2x2())}
        ],
        "textures": [{"source": 0}, {"source": 1}, {"source": 0, "sampler": 0}],
        "samplers": [{"wrapS": 33071, "wrapT": 33648, "magFilter": 9728, "minFilter": 9984}],
        "materials": [
            {"name": "all",
             "pbrMetallicRoughness": {
                 "baseColorFactor": [0.5, 0.25, 1.0, 0.75],
                 "baseColorTexture": t(0, tt(json!({"offset": [0.5, 0.25], "rotation": 1.5, "scale": [2.0, 3.0]}))),
                 "metallicFactor": 0.3, "roughnessFactor": 0.6,
                 "metallicRoughnessTexture": t(1, json!({"texCoord": 1}))},
             "normalTexture": t(2, json!({"scale": 0.5, "extensions": {"KHR_texture_transform": {"scale": [4.0, 4.0], "texCoord": 1}}})),
             "occlusionTexture": t(1, json!({"strength": 0.25, "texCoord": 1})),
             "emissiveTexture": t(0, tt(json!({"rotation": -0.5}))),
             "emissiveFactor": [1.0, 0.5, 0.25],
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 8.0}},
             "alphaMode": "MASK",
             "doubleSided": true},
            {"alphaMode": "MASK", "alphaCutoff": 0.3, "extensions": {"KHR_materials_unlit": {}}},
            {"alphaMode": "BLEND"},
            {"alphaMode": "OPAQUE", "alphaCutoff": 0.9}
        ],
        "meshes": [{"primitives": prims}],
        "nodes": [{"mesh": 0}]
    }));
    let scene = load(&doc).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    assert_eq!(scene.assets.textures.len(), 2, "one texture per image");
    let m = &scene.assets.materials;
    let all = &m[0];
    assert_eq!(all.name, "all");
    assert_eq!(all.base_color, [0.5, 0.25, 1.0, 0.75]);
    assert_eq!((all.metallic, all.roughness), (0.3, 0.6));
    let base = all.base_color_texture.unwrap();
    assert_eq!((base.texture, base.tex_coord), (TextureId(0), 0));
    assert_eq!(
        base.transform,
        UvTransform {
            offset: [0.5, 0.25],
            rotation: 1.5,
            scale: [2.0, 3.0]
        }
    );
    assert_eq!(
        base.sampler,
        Sampler::default(),
        "no sampler: trilinear repeat"
    );
    let mr = all.metallic_roughness_texture.unwrap();
    assert_eq!((mr.texture, mr.tex_coord), (TextureId(1), 1));
    assert!(mr.transform.is_identity());
    let normal = all.normal_texture.unwrap();
    assert_eq!(all.normal_scale, 0.5);
    assert_eq!(
        (normal.texture, normal.tex_coord),
        (TextureId(0), 1),
        "the transform's texCoord overrides the textureInfo's"
    );
    assert_eq!(normal.transform.scale, [4.0, 4.0]);
    assert_ne!(normal.sampler, Sampler::default(), "texture 2's sampler");
    let occ = all.occlusion_texture.unwrap();
    assert_eq!(
        (occ.texture, occ.tex_coord, all.occlusion_strength),
        (TextureId(1), 1, 0.25)
    );
    let em = all.emissive_texture.unwrap();
    assert_eq!((em.texture, em.transform.rotation), (TextureId(0), -0.5));
    assert_eq!(
        all.emissive,
        [8.0, 4.0, 2.0],
        "emissiveFactor x emissiveStrength"
    );
    assert_eq!(
        all.alpha_mode,
        AlphaMode::Mask { cutoff: 0.5 },
        "default alphaCutoff"
    );
    assert!(all.double_sided && !all.unlit);
    assert_eq!(all.textures().count(), 5);

    assert_eq!(m[1].alpha_mode, AlphaMode::Mask { cutoff: 0.3 });
    assert!(m[1].unlit && !m[1].double_sided && !m[1].is_textured());
    assert_eq!(m[2].alpha_mode, AlphaMode::Blend);
    assert_eq!(
        m[3].alpha_mode,
        AlphaMode::Opaque,
        "alphaCutoff ignored unless MASK"
    );
    assert!(!m[3].unlit);

    // TEXCOORD_1 is imported, and tangents exist only where a normal map is used.
    let mesh0 = &scene.assets.meshes[0];
    assert_eq!(mesh0.uv1.as_deref(), Some(&[[0.5, 0.5]; 4][..]));
    assert!(mesh0.tangents.is_some());
    assert!(
        scene.assets.meshes[1..]
            .iter()
            .all(|m| m.tangents.is_none())
    );
}

#[test]
fn samplers_map_wrap_modes_and_every_filter() {
    use lamplight::scene::{Filter, Sampler, Wrap};
    let samplers = json!([
        {},
        {"wrapS": 33071, "wrapT": 33648, "magFilter": 9728, "minFilter": 9728},
        {"wrapS": 33648, "wrapT": 10497, "magFilter": 9729, "minFilter": 9729},
        {"minFilter": 9984},
        {"minFilter": 9985},
        {"minFilter": 9986},
        {"minFilter": 9987}
    ]);
    let n = samplers.as_array().unwrap().len();
    let textures: Vec<Value> = (0..n).map(|s| json!({"source": 0, "sampler": s})).collect();
    let materials: Vec<Value> = (0..n)
        .map(|t| json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": t}}}))
        .collect();
    let doc = json!({
        "asset": {"version": "2.0"},
        "images": [{"uri": data_uri("image/png", &png_2x2())}],
        "samplers": samplers, "textures": textures, "materials": materials
    });
    let scene = load(&doc).unwrap();
    let got: Vec<Sampler> = scene
        .assets
        .materials
        .iter()
        .map(|m| m.base_color_texture.unwrap().sampler)
        .collect();
    let (n, l) = (Filter::Nearest, Filter::Linear);
    let s = |wrap_u, wrap_v, mag_filter, min_filter, mipmaps, mip_filter| Sampler {
        wrap_u,
        wrap_v,
        mag_filter,
        min_filter,
        mipmaps,
        mip_filter,
    };
    let r = Wrap::Repeat;
    assert_eq!(
        got,
        [
            Sampler::default(),
            s(Wrap::ClampToEdge, Wrap::MirroredRepeat, n, n, false, l),
            s(Wrap::MirroredRepeat, r, l, l, false, l),
            s(r, r, l, n, true, n),
            s(r, r, l, l, true, n),
            s(r, r, l, n, true, l),
            s(r, r, l, l, true, l),
        ]
    );
    assert_eq!(
        got[0],
        s(r, r, l, l, true, l),
        "the default is trilinear repeat"
    );
    assert_eq!(
        scene.assets.textures.len(),
        1,
        "samplers do not duplicate images"
    );

    // A dangling sampler is a typed error.
    let mut bad = doc.clone();
    bad["textures"][0]["sampler"] = json!(99);
    assert!(matches!(
        load_err(&bad),
        SceneError::MissingReference {
            kind: "sampler",
            index: 99,
            ..
        }
    ));
    // A malformed transform is a parse error, not a panic.
    let mut bad = doc;
    bad["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"offset": [1.0]}});
    let e = load_err(&bad);
    assert!(
        matches!(e, SceneError::Parse(_)) && e.to_string().contains("offset"),
        "{e}"
    );
}

#[test]
fn unimplemented_optional_extensions_warn_once_each() {
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_clearcoat", "KHR_texture_transform",
                           "KHR_materials_unlit", "EXT_meshopt_compression", "KHR_materials_clearcoat",
                           "KHR_materials_emissive_strength"]
    });
    let scene = load(&doc).unwrap();
    assert_eq!(
        scene.warnings,
        [
            "optional extension KHR_materials_clearcoat is not implemented; ignored",
            "optional extension EXT_meshopt_compression is not implemented; ignored"
        ]
    );
    // Implemented ones may be required.
    let doc = json!({"asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_texture_transform", "KHR_materials_unlit"],
        "extensionsRequired": ["KHR_texture_transform", "KHR_materials_unlit"]});
    assert!(load(&doc).unwrap().warnings.is_empty());
    // Unimplemented required ones stay an error.
    let doc = json!({"asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_materials_clearcoat"], "extensionsRequired": ["KHR_materials_clearcoat"]});
    assert!(matches!(
        load_err(&doc),
        SceneError::UnsupportedRequiredExtension(name) if name == "KHR_materials_clearcoat"
    ));
}

/// A normal-mapped quad's tangents, for the given UVs (and an optional TANGENT accessor).
fn quad_tangents(uvs: [[f32; 2]; 4], tangents: Option<&[[f32; 4]]>) -> Result<Scene, SceneError> {
    let mut b = Builder::default();
    let extra = match tangents {
        Some(t) => json!({"TANGENT": vec4_accessor(&mut b, t)}),
        None => json!({}),
    };
    let prim = quad(&mut b, uvs, Some(0), extra);
    let plain = quad(&mut b, uvs, Some(1), json!({}));
    load(&b.gltf(json!({
        "images": [{"uri": data_uri("image/png", &png_2x2())}],
        "textures": [{"source": 0}],
        "materials": [
            {"normalTexture": {"index": 0}},
            {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}
        ],
        "meshes": [{"primitives": [prim, plain]}],
        "nodes": [{"mesh": 0}]
    })))
}

fn assert_tangents(scene: &Scene, expect: [f32; 4], what: &str) {
    let t = scene.assets.meshes[0].tangents.as_ref().expect(what);
    assert_eq!(t.len(), 4);
    for v in t {
        assert!(
            Vec3::from_slice(&v[..3]).abs_diff_eq(Vec3::from_slice(&expect[..3]), 1e-5)
                && v[3] == expect[3],
            "{what}: {v:?}, expected {expect:?}"
        );
    }
    assert!(
        scene.assets.meshes[1].tangents.is_none(),
        "no normal map, no tangents"
    );
}

#[test]
fn mikktspace_tangents_follow_u_and_flip_w_when_mirrored() {
    // Upright image: T = +U = world +X, and B = cross(N, T) * w = +Y is up the image
    // (the normal map's +Y), so w = +1.
    let scene = quad_tangents(UPRIGHT_UVS, None).unwrap();
    assert_tangents(&scene, [1.0, 0.0, 0.0, 1.0], "upright");
    // U mirrored: T = -X, and the frame is mirrored: w = -1.
    let mirrored = UPRIGHT_UVS.map(|[u, v]| [1.0 - u, v]);
    assert_tangents(
        &quad_tangents(mirrored, None).unwrap(),
        [-1.0, 0.0, 0.0, -1.0],
        "mirrored U",
    );
    // V mirrored (image upside down): T = +X still, w = -1.
    let flipped = UPRIGHT_UVS.map(|[u, v]| [u, 1.0 - v]);
    assert_tangents(
        &quad_tangents(flipped, None).unwrap(),
        [1.0, 0.0, 0.0, -1.0],
        "mirrored V",
    );
    // UV rotated a quarter turn: U runs up the quad.
    let turned = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]];
    assert_tangents(
        &quad_tangents(turned, None).unwrap(),
        [0.0, 1.0, 0.0, 1.0],
        "U along +Y",
    );
}

#[test]
fn degenerate_uvs_get_a_perpendicular_unit_tangent() {
    for uvs in [
        [[0.0; 2]; 4],
        [[0.5, 0.5], [0.5, 0.5], [1.0, 1.0], [1.0, 1.0]],
    ] {
        let scene = quad_tangents(uvs, None).unwrap();
        let t = scene.assets.meshes[0].tangents.as_ref().unwrap();
        for v in t {
            let d = Vec3::from_slice(&v[..3]);
            assert!(
                v.iter().all(|c| c.is_finite())
                    && (d.length() - 1.0).abs() < 1e-5
                    && d.dot(Vec3::Z).abs() < 1e-5
                    && v[3].abs() == 1.0,
                "{uvs:?}: {v:?}"
            );
        }
    }
}

#[test]
fn tangent_attribute_is_used_and_validated() {
    // The file's tangents win over generated ones (normalised, w kept).
    let file = [[0.0, 2.0, 0.0, -1.0]; 4];
    let scene = quad_tangents(UPRIGHT_UVS, Some(&file)).unwrap();
    assert_tangents(&scene, [0.0, 1.0, 0.0, -1.0], "from TANGENT");
    for (bad, why) in [
        ([0.0, 1.0, 0.0, 0.0], "w = 0"),
        ([f32::NAN, 1.0, 0.0, 1.0], "not finite"),
        ([0.0, 0.0, 0.0, 1.0], "zero direction"),
    ] {
        let mut t = file;
        t[2] = bad;
        let e = quad_tangents(UPRIGHT_UVS, Some(&t)).unwrap_err();
        assert!(
            matches!(e, SceneError::InvalidAccessor { .. })
                && e.to_string().contains("TANGENT of vertex 2")
                && e.to_string().contains(why),
            "{why}: {e}"
        );
    }
}

#[test]
fn texcoord_out_of_range_policies() {
    // TEXCOORD_2 and up: lamplight has two UV sets, so a warning and TEXCOORD_0.
    let mut b = Builder::default();
    let prim = quad(&mut b, UPRIGHT_UVS, Some(0), json!({}));
    let mut doc = b.gltf(json!({
        "images": [{"uri": data_uri("image/png", &png_2x2())}],
        "textures": [{"source": 0}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0, "texCoord": 3}}}],
        "meshes": [{"primitives": [prim]}],
        "nodes": [{"mesh": 0}]
    }));
    let scene = load(&doc).unwrap();
    assert_eq!(
        scene.assets.materials[0]
            .base_color_texture
            .unwrap()
            .tex_coord,
        0
    );
    assert_eq!(
        scene.warnings,
        [
            "material 0 baseColorTexture: TEXCOORD_3 is not supported (only TEXCOORD_0 and TEXCOORD_1); using TEXCOORD_0 instead"
        ]
    );
    // TEXCOORD_1 on a primitive that has none: a typed error (the glTF validator's
    // MESH_PRIMITIVE_TOO_FEW_TEXCOORDS), since TEXCOORD_1 doubles as lightmap UVs.
    doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] = json!(1);
    let e = load_err(&doc);
    assert!(
        matches!(
            e,
            SceneError::MissingTexCoord {
                mesh: 0,
                primitive: 0,
                material: 0,
                set: 1
            }
        ) && e.to_string().contains("TEXCOORD_1"),
        "{e}"
    );
}

fn encode(img: image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, format).unwrap();
    out.into_inner()
}

/// One material per image file written into `dir`; returns the loaded textures in order.
fn load_images(dir: &Path, files: &[(&str, &[u8])]) -> Result<Scene, SceneError> {
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    let images: Vec<Value> = files.iter().map(|(n, _)| json!({"uri": n})).collect();
    let textures: Vec<Value> = (0..files.len()).map(|i| json!({"source": i})).collect();
    let materials: Vec<Value> = (0..files.len())
        .map(|t| json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": t}}}))
        .collect();
    let doc = json!({"asset": {"version": "2.0"}, "images": images, "textures": textures, "materials": materials});
    let path = dir.join("scene.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    load_gltf(&path)
}

#[test]
fn image_formats_become_rgba8() {
    use image::{DynamicImage, ImageBuffer, ImageFormat, Luma, LumaA, Rgb, Rgba};
    let dir = temp_dir("formats");
    let png16 = DynamicImage::ImageRgba16(ImageBuffer::from_fn(3, 2, |x, y| {
        Rgba([x as u16 * 30000, y as u16 * 65535, 0x8080, 65535])
    }));
    let grey = DynamicImage::ImageLuma8(ImageBuffer::from_fn(5, 3, |x, y| {
        Luma([(x * 50 + y) as u8])
    }));
    let grey_alpha = DynamicImage::ImageLumaA8(ImageBuffer::from_fn(2, 2, |x, y| {
        LumaA([(x * 200) as u8, (y * 255) as u8])
    }));
    let grey16 =
        DynamicImage::ImageLuma16(ImageBuffer::from_fn(2, 1, |x, _| Luma([x as u16 * 65535])));
    let jpeg = DynamicImage::ImageRgb8(ImageBuffer::from_pixel(16, 8, Rgb([200, 100, 50])));
    let one = DynamicImage::ImageRgba8(ImageBuffer::from_pixel(1, 1, Rgba([1, 2, 3, 4])));
    let npot = DynamicImage::ImageRgb8(ImageBuffer::from_fn(7, 13, |x, y| {
        Rgb([x as u8, y as u8, 9])
    }));
    let files: Vec<(&str, Vec<u8>)> = vec![
        ("rgba16.png", encode(png16, ImageFormat::Png)),
        ("grey.png", encode(grey, ImageFormat::Png)),
        ("grey_alpha.png", encode(grey_alpha, ImageFormat::Png)),
        ("grey16.png", encode(grey16, ImageFormat::Png)),
        ("colour.jpg", encode(jpeg, ImageFormat::Jpeg)),
        ("one.png", encode(one, ImageFormat::Png)),
        ("npot.png", encode(npot, ImageFormat::Png)),
    ];
    let refs: Vec<(&str, &[u8])> = files.iter().map(|(n, b)| (*n, &b[..])).collect();
    let scene = load_images(&dir, &refs).unwrap();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let t = &scene.assets.textures;
    let px = |i: usize, x: u32, y: u32| {
        let at = ((y * t[i].width + x) * 4) as usize;
        <[u8; 4]>::try_from(&t[i].rgba8[at..at + 4]).unwrap()
    };
    for tex in t {
        assert_eq!(
            tex.rgba8.len(),
            (tex.width * tex.height * 4) as usize,
            "{}",
            tex.name
        );
    }
    assert_eq!((t[0].width, t[0].height), (3, 2));
    assert_eq!(px(0, 2, 1), [233, 255, 128, 255], "16-bit scaled to 8");
    assert_eq!(px(0, 0, 0), [0, 0, 128, 255]);
    assert_eq!(px(1, 4, 2), [202, 202, 202, 255], "grey replicated, opaque");
    assert_eq!(px(2, 1, 1), [200, 200, 200, 255], "grey + alpha");
    assert_eq!(px(2, 0, 0), [0, 0, 0, 0]);
    assert_eq!((px(3, 0, 0), px(3, 1, 0)), ([0, 0, 0, 255], [255; 4]));
    let j = px(4, 8, 4);
    assert!(
        j[3] == 255
            && [200, 100, 50]
                .iter()
                .zip(j)
                .all(|(a, b)| (*a - b as i32).abs() <= 4),
        "JPEG: {j:?}"
    );
    assert_eq!((t[5].width, t[5].height, px(5, 0, 0)), (1, 1, [1, 2, 3, 4]));
    assert_eq!(
        (t[6].width, t[6].height, px(6, 6, 12)),
        (7, 13, [6, 12, 9, 255])
    );

    // Corrupt bytes and a missing file are image errors naming the image.
    let e = load_images(
        &dir,
        &[
            ("ok.png", &png_2x2()),
            ("bad.png", b"\x89PNG\r\n\x1a\nnope"),
        ],
    )
    .unwrap_err();
    assert!(matches!(e, SceneError::Image { index: 1, .. }), "{e}");
    let truncated = &png_2x2()[..40];
    let e = load_images(&dir, &[("cut.png", truncated)]).unwrap_err();
    assert!(matches!(e, SceneError::Image { index: 0, .. }), "{e}");
    std::fs::remove_file(dir.join("cut.png")).unwrap();
    let mut doc: Value =
        serde_json::from_slice(&std::fs::read(dir.join("scene.gltf")).unwrap()).unwrap();
    doc["images"][0]["uri"] = json!("gone.png");
    let e = load_gltf_slice(&serde_json::to_vec(&doc).unwrap(), Some(&dir)).unwrap_err();
    assert!(
        matches!(e, SceneError::Image { index: 0, .. }) && e.to_string().contains("gone.png"),
        "{e}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// The largest accepted size loads (memory: 256 MiB grey decoded, 1 GiB RGBA8 kept);
/// one texel more is a typed error.
#[test]
fn texture_16384_squared_loads_and_larger_is_refused() {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let dir = temp_dir("huge");
    let png = |w: u32, h: u32| {
        let mut pixels = vec![0u8; (w * h) as usize];
        pixels[w as usize + 1] = 77; // texel (1, 1)
        let mut out = Vec::new();
        PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::NoFilter)
            .write_image(&pixels, w, h, image::ExtendedColorType::L8)
            .unwrap();
        out
    };
    let big = png(16384, 16384);
    let scene = load_images(&dir, &[("big.png", &big)]).unwrap();
    drop(big);
    let t = &scene.assets.textures[0];
    assert_eq!((t.width, t.height), (16384, 16384));
    assert_eq!(t.rgba8.len(), 16384 * 16384 * 4);
    let at = (16384 + 1) * 4;
    assert_eq!(&t.rgba8[at..at + 4], &[77, 77, 77, 255]);
    drop(scene);
    let e = load_images(&dir, &[("wide.png", &png(16385, 2))]).unwrap_err();
    assert!(matches!(e, SceneError::Image { index: 0, .. }), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Policy: an image outside the scene's folder (`..` or an absolute path) loads, with a
/// warning naming it.
#[test]
fn image_outside_the_scene_folder_loads_with_a_warning() {
    let dir = temp_dir("outside");
    let inner = dir.join("scene");
    std::fs::create_dir_all(inner.join("tex")).unwrap();
    std::fs::write(dir.join("up.png"), png_2x2()).unwrap();
    std::fs::write(inner.join("tex/in.png"), png_2x2()).unwrap();
    let abs = dir.join("up.png").to_str().unwrap().to_owned();
    let doc = json!({
        "asset": {"version": "2.0"},
        "images": [{"uri": "../up.png"}, {"uri": abs}, {"uri": "tex/../tex/in.png"}, {"uri": "./tex/in.png"}],
        "textures": [{"source": 0}, {"source": 1}, {"source": 2}, {"source": 3}],
        "materials": (0..4).map(|t| json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": t}}})).collect::<Vec<_>>()
    });
    let path = inner.join("scene.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = load_gltf(&path).unwrap();
    assert_eq!(scene.assets.textures.len(), 4);
    assert!(
        scene
            .assets
            .textures
            .iter()
            .all(|t| t.rgba8 == PIXELS.concat())
    );
    assert_eq!(
        scene.warnings,
        [
            "image 0 (../up.png) lies outside the scene file's folder; loaded anyway".to_owned(),
            format!("image 1 ({abs}) lies outside the scene file's folder; loaded anyway"),
        ]
    );
    std::fs::remove_dir_all(dir).unwrap();
}

fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("assets/scenes/{name}.gltf"))
}

/// The generated textured scenes (assets/scenes/make_textured.py, make_arena.py
/// --textured): each loads without warnings, with a camera and lights, and has the
/// material features it exists to show.
#[test]
fn textured_scenes_import_cleanly() {
    use lamplight::scene::{AlphaMode, Wrap};
    let load_clean = |name: &str| {
        let scene = load_gltf(&scene_path(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(scene.warnings.is_empty(), "{name}: {:?}", scene.warnings);
        assert!(
            !scene.cameras.is_empty() && !scene.lights.is_empty(),
            "{name}"
        );
        assert!(
            scene
                .assets
                .textures
                .iter()
                .all(|t| t.width <= 256 && t.height <= 256)
        );
        scene
    };

    let s = load_clean("textured_normal_plane");
    let m = &s.assets.materials[0];
    assert!(m.normal_texture.is_some());
    let t = s.assets.meshes[0]
        .tangents
        .as_ref()
        .expect("generated tangents");
    assert!(
        t.iter()
            .all(|t| Vec3::from_slice(&t[..3]).abs_diff_eq(Vec3::X, 1e-5) && t[3] == 1.0),
        "{t:?}"
    );
    let LightKind::Directional { .. } = s.lights[0].kind else {
        panic!()
    };
    let to_light = s.lights[0].world.transform_vector3(Vec3::Z).normalize();
    assert!(to_light.y > 0.1 && to_light.y < 0.35, "grazing: {to_light}");

    let s = load_clean("textured_mr_checker");
    assert!(
        s.assets
            .materials
            .iter()
            .all(|m| m.metallic_roughness_texture.is_some())
    );

    let s = load_clean("textured_alpha_fence");
    let fence = s
        .assets
        .materials
        .iter()
        .find(|m| m.name == "fence")
        .unwrap();
    assert_eq!(fence.alpha_mode, AlphaMode::Mask { cutoff: 0.5 });
    assert!(fence.double_sided && fence.base_color_texture.is_some());
    assert_eq!(s.shadow_lights.len(), 1);
    let alpha = &s.assets.textures[0].rgba8;
    assert!(alpha.chunks(4).any(|p| p[3] == 0) && alpha.chunks(4).any(|p| p[3] == 255));

    let s = load_clean("textured_leaf");
    let leaf = s.instances.iter().find(|i| i.name == "leaf").unwrap();
    let m = &s.assets.materials[leaf.material.0 as usize];
    assert!(m.double_sided && matches!(m.alpha_mode, AlphaMode::Mask { .. }));
    let front = leaf.world.transform_vector3(Vec3::Z);
    let cam = s.camera().world;
    let to_cam = cam.w_axis.truncate() - leaf.world.w_axis.truncate();
    assert!(front.dot(to_cam) < 0.0, "the camera sees the leaf's back");

    let s = load_clean("textured_transform");
    let refs: Vec<_> = s
        .assets
        .materials
        .iter()
        .map(|m| m.base_color_texture.unwrap())
        .collect();
    assert_eq!(refs.len(), 9);
    assert!(refs[0].transform.is_identity());
    assert!(refs[1..8].iter().all(|r| !r.transform.is_identity()));
    assert_eq!(refs[8].tex_coord, 1, "texCoord override");
    assert!(refs.iter().all(|r| (r.sampler.wrap_u, r.sampler.wrap_v) == (Wrap::ClampToEdge, Wrap::ClampToEdge)));

    let s = load_clean("arena_textured_256");
    let plain = load_gltf(&arena_path(256)).unwrap();
    assert_eq!(s.instances.len(), plain.instances.len());
    assert_eq!(s.lights.len(), plain.lights.len());
    assert_eq!(s.camera().world, plain.camera().world);
    for (a, b) in s.lights.iter().zip(&plain.lights) {
        assert_eq!((a.kind, a.world), (b.kind, b.world));
    }
    for (a, b) in s.instances.iter().zip(&plain.instances) {
        assert_eq!(a.world, b.world);
        let (ma, mb) = (
            &s.assets.meshes[a.mesh.0 as usize],
            &plain.assets.meshes[b.mesh.0 as usize],
        );
        assert_eq!((&ma.positions, &ma.indices), (&mb.positions, &mb.indices));
        assert!(ma.tangents.is_some());
    }
    assert!(
        s.assets
            .materials
            .iter()
            .all(|m| m.base_color_texture.is_some()
                && m.normal_texture.is_some()
                && m.metallic_roughness_texture.is_some())
    );
}

/// Hostile values in the new material fields: each loads or is a typed error.
#[test]
fn mutated_materials_never_panic() {
    let mut b = Builder::default();
    let prim = quad(&mut b, UPRIGHT_UVS, Some(0), json!({}));
    let base = b.gltf(json!({
        "images": [{"uri": data_uri("image/png", &png_2x2())}],
        "samplers": [{}],
        "textures": [{"source": 0, "sampler": 0}],
        "materials": [{"normalTexture": {"index": 0, "extensions": {"KHR_texture_transform": {}}}}],
        "meshes": [{"primitives": [prim]}],
        "nodes": [{"mesh": 0}]
    }));
    load(&base).unwrap();
    let tt = "/materials/0/normalTexture/extensions/KHR_texture_transform";
    let edits: Vec<(String, Value)> = vec![
        (format!("{tt}/rotation"), json!("x")),
        (format!("{tt}/rotation"), json!(1e39)),
        (format!("{tt}/scale"), json!([1e39, 1])),
        (format!("{tt}/scale"), json!(3)),
        (format!("{tt}/offset"), json!([1, 2, 3])),
        (format!("{tt}/texCoord"), json!(-1)),
        (format!("{tt}/texCoord"), json!(u64::MAX)),
        (format!("{tt}/texCoord"), json!(1)),
        (format!("{tt}/texCoord"), json!(7)),
        (
            "/materials/0/normalTexture/texCoord".into(),
            json!(u64::MAX),
        ),
        ("/materials/0/normalTexture/scale".into(), json!(-3)),
        ("/materials/0/normalTexture/index".into(), json!(5)),
        ("/materials/0/alphaMode".into(), json!("SOMETIMES")),
        ("/materials/0/alphaCutoff".into(), json!(-1)),
        (
            "/materials/0/extensions".into(),
            json!({"KHR_materials_unlit": 5}),
        ),
        ("/samplers/0/wrapS".into(), json!(1)),
        ("/samplers/0/minFilter".into(), json!(0)),
        ("/textures/0/sampler".into(), json!(3)),
        ("/textures/0/source".into(), json!(9)),
        ("/images/0/uri".into(), json!("data:image/png;base64,AAAA")),
    ];
    for (pointer, value) in edits {
        let mut doc = base.clone();
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        doc.pointer_mut(parent)
            .and_then(Value::as_object_mut)
            .unwrap_or_else(|| panic!("{pointer}"))
            .insert(key.to_owned(), value);
        let _ = load(&doc);
    }
}
