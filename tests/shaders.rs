//! CPU-only: every shader variant parses and validates with naga, and the Rust
//! mirrors of WGSL structs have naga's sizes and offsets.

use lamplight::render::gpu_types::{
    GpuInstance, GpuLight, GpuMaterial, GpuShadowMap, GpuShadowView, ViewUniform,
};
use lamplight::render::shader_lib::{SOURCES, ShaderVariant, all_variants, assemble};
use std::mem::{offset_of, size_of};

fn module(variant: &ShaderVariant) -> naga::Module {
    let src = assemble(variant).unwrap_or_else(|e| panic!("{}: {e}", variant.label()));
    naga::front::wgsl::parse_str(&src)
        .unwrap_or_else(|e| panic!("{}: {}", variant.label(), e.emit_to_string(&src)))
}

#[test]
fn every_variant_validates() {
    let variants = all_variants();
    assert!(variants.len() >= 16);
    for v in &variants {
        let m = module(v);
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&m)
        .unwrap_or_else(|e| panic!("{}: {}", v.label(), e.emit_to_string(&assemble(v).unwrap())));
    }
}

#[test]
fn every_entry_file_is_a_listed_variant() {
    for (path, _) in SOURCES.iter().filter(|(p, _)| !p.starts_with("common/")) {
        assert!(
            all_variants().iter().any(|v| v.path == *path),
            "{path} is never validated"
        );
    }
}

#[test]
fn validation_rejects_a_broken_shader() {
    let bad = "@fragment fn fs() -> @location(0) vec4<f32> { return vec3<f32>(1.0); }";
    let m = naga::front::wgsl::parse_str(bad);
    let invalid = match m {
        Err(_) => true,
        Ok(m) => naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&m)
        .is_err(),
    };
    assert!(
        invalid,
        "a shader returning the wrong type must not validate"
    );
}

/// (size, [(member, offset)]) of a WGSL struct as naga lays it out.
fn wgsl_layout(m: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    for (_, ty) in m.types.iter() {
        if ty.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                return (
                    *span,
                    members
                        .iter()
                        .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset))
                        .collect(),
                );
            }
        }
    }
    panic!("struct {name} not found");
}

macro_rules! assert_layout {
    ($module:expr, $wgsl:literal, $rust:ty, [$($field:ident),* $(,)?]) => {{
        let (size, members) = wgsl_layout(&$module, $wgsl);
        assert_eq!(size as usize, size_of::<$rust>(), "size of {}", $wgsl);
        let rust: Vec<(String, u32)> = vec![$((stringify!($field).to_string(), offset_of!($rust, $field) as u32)),*];
        assert_eq!(members, rust, "members of {}", $wgsl);
    }};
}

#[test]
fn rust_mirrors_match_wgsl_layouts() {
    let lighting = module(&ShaderVariant::new("lighting/deferred.wgsl", &[]));
    assert_layout!(
        lighting,
        "View",
        ViewUniform,
        [
            clip_from_world,
            world_from_view,
            view_from_world,
            camera_position,
            ambient_exposure,
            background,
            size,
            projection,
            light_count,
            debug_view,
            tonemap,
            material_count,
            depth_bounds,
            flags
        ]
    );
    assert_layout!(
        lighting,
        "Light",
        GpuLight,
        [
            position_range,
            radiance_type,
            direction_cos_outer,
            params,
            cull_sphere
        ]
    );
    // The uniform light table: the first four members of `Light`, 64 bytes apart.
    let ubo = module(&ShaderVariant::new(
        "lighting/deferred.wgsl",
        &["LIGHT_UBO"],
    ));
    let (size, members) = wgsl_layout(&ubo, "ShadeLight");
    assert_eq!(
        size as usize,
        lamplight::render::scene_gpu::LIGHT_UBO_STRIDE
    );
    let light = wgsl_layout(&lighting, "Light").1;
    assert_eq!(members[..], light[..4]);
    let (table, _) = wgsl_layout(&ubo, "LightTable");
    assert_eq!(
        table as usize,
        lamplight::render::passes::LIGHT_UBO_CAPACITY
            * lamplight::render::scene_gpu::LIGHT_UBO_STRIDE
    );
    assert_layout!(
        lighting,
        "Material",
        GpuMaterial,
        [base_color, emissive_roughness, params]
    );
    let environment = module(&ShaderVariant::new(
        "lighting/deferred.wgsl",
        &["ENVIRONMENT"],
    ));
    assert_layout!(
        environment,
        "EnvironmentUniform",
        lamplight::render::passes::environment::EnvironmentUniform,
        [sh, params]
    );
    let gbuffer = module(&ShaderVariant::new("gbuffer/gbuffer.wgsl", &[]));
    assert_layout!(
        gbuffer,
        "Instance",
        GpuInstance,
        [world_from_object, normal_from_object, ids]
    );
    // `MaterialMaps`: the bytes the shader reads, at the Rust struct's offsets (the Rust
    // struct is padded to the uniform offset alignment).
    use lamplight::render::textures::{GpuMaterialMaps, MATERIAL_MAPS_SIZE};
    let maps = module(&ShaderVariant::new("gbuffer/gbuffer.wgsl", &["MAPS"]));
    let (size, members) = wgsl_layout(&maps, "MaterialMaps");
    assert_eq!(size as u64, MATERIAL_MAPS_SIZE);
    assert_eq!(
        members,
        [
            (
                "slots".to_string(),
                offset_of!(GpuMaterialMaps, slots) as u32
            ),
            (
                "base_color".to_string(),
                offset_of!(GpuMaterialMaps, base_color) as u32
            ),
            (
                "factors".to_string(),
                offset_of!(GpuMaterialMaps, factors) as u32
            ),
            (
                "emissive_cutoff".to_string(),
                offset_of!(GpuMaterialMaps, emissive_cutoff) as u32
            ),
        ]
    );
    assert_eq!(
        size_of::<GpuMaterialMaps>() as u64,
        lamplight::render::scene_gpu::MATERIAL_MAPS_STRIDE
    );
    let shadowed = module(&ShaderVariant::new("lighting/deferred.wgsl", &["SHADOWS"]));
    assert_layout!(
        shadowed,
        "ShadowMap",
        GpuShadowMap,
        [clip_from_camera, viewport, extent, params, split]
    );
    let depth = module(&ShaderVariant::new("shadows/depth.wgsl", &[]));
    assert_layout!(
        depth,
        "ShadowView",
        GpuShadowView,
        [clip_from_camera, camera]
    );
}

#[test]
fn shadow_filter_codes_agree_between_rust_and_wgsl() {
    use lamplight::render::passes::shadows::*;
    let f = "common/shadows.wgsl";
    assert_eq!(wgsl_const(f, "SHADOW_HARD"), FILTER_HARD);
    assert_eq!(wgsl_const(f, "SHADOW_PCF"), FILTER_PCF);
    assert_eq!(wgsl_const(f, "SHADOW_PCSS"), FILTER_PCSS);
}

/// `const NAME: u32 = Nu;` in a shader file.
fn wgsl_const(file: &str, name: &str) -> u32 {
    let src = SOURCES.iter().find(|(p, _)| *p == file).unwrap().1;
    let line = src
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("const {name}: u32 = ")))
        .unwrap_or_else(|| panic!("{name} not in {file}"));
    line.split('=')
        .nth(1)
        .unwrap()
        .trim()
        .trim_end_matches(';')
        .trim_end_matches('u')
        .parse()
        .unwrap()
}

#[test]
fn material_capacity_covers_every_gbuffer_id() {
    assert_eq!(
        wgsl_const("common/material.wgsl", "MATERIAL_CAPACITY") as usize,
        lamplight::render::gbuffer::MAX_MATERIALS
    );
}

#[test]
fn grid_constants_agree_between_rust_and_wgsl() {
    use lamplight::render::passes::clustered::*;
    assert_eq!(wgsl_const("common/tiles.wgsl", "TILE"), TILE);
    assert_eq!(
        wgsl_const("common/clusters.wgsl", "CLUSTER_TILE"),
        CLUSTER_TILE
    );
    assert_eq!(
        wgsl_const("common/clusters.wgsl", "CLUSTER_SLICES"),
        CLUSTER_SLICES
    );
}

#[test]
fn lightmap_variants_are_validated_and_read_the_baked_target() {
    use lamplight::render::passes::{
        LIGHTMAP_SHADERS, gbuffer, lighting_flag_sets, lighting_flags_possible, with_lightmaps,
    };
    let all = all_variants();
    let listed =
        |path: &str, flags: &[&str]| all.iter().any(|v| v.path == path && v.flags == flags);
    for flags in [
        &["LIGHTMAPS"][..],
        &["LIGHTMAPS", "LIGHTMAPPED"],
        &["LIGHTMAPS", "LIGHTMAPPED", "BICUBIC"],
        &["MAPS", "ALPHA_MASK", "LIGHTMAPS", "LIGHTMAPPED"],
    ] {
        assert!(listed(gbuffer::PATH, flags), "{flags:?}");
    }
    for path in LIGHTMAP_SHADERS {
        let sets = lighting_flag_sets(None).iter().enumerate();
        for (_, flags) in sets.filter(|(i, _)| lighting_flags_possible(*i)) {
            let f = with_lightmaps(flags);
            assert!(f.contains(&"LIGHTMAPS") && f.len() == flags.len() + 1);
            assert!(listed(path, f), "{path} {f:?} is never validated");
            // The LIGHTMAPS variant declares binding 8, the plain one does not.
            let src = assemble(&ShaderVariant::new(path, f)).unwrap();
            assert!(
                src.contains("@binding(8) var baked_texture"),
                "{path} {f:?}"
            );
            let plain = assemble(&ShaderVariant::new(path, flags)).unwrap();
            assert!(!plain.contains("baked_texture"), "{path} {flags:?}");
        }
    }
    // The lightmapped G-buffer variant takes the corner's atlas UV at location 3, which
    // the pipeline's 40-byte vertex layout feeds.
    let src = assemble(&ShaderVariant::new(
        gbuffer::PATH,
        &["LIGHTMAPS", "LIGHTMAPPED"],
    ))
    .unwrap();
    assert!(src.contains("@location(3) lightmap_uv"));
    assert!(
        !assemble(&ShaderVariant::new(gbuffer::PATH, &[]))
            .unwrap()
            .contains("lightmap_uv")
    );
    assert_eq!(lamplight::render::scene_gpu::LIGHTMAPPED_VERTEX_STRIDE, 40);
}
