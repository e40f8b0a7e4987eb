// G-buffer pass: albedo, packed normal + material ID, reverse-Z depth. Under LIGHTMAPS
// (a frame with lightmaps) also the baked target: rgb lightmap irradiance and a = 1 for
// lightmapped instances (LIGHTMAPPED, drawn de-indexed with per-corner atlas UVs), zero
// for the others.
#include "common/instance.wgsl"
#include "common/gbuffer.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<storage, read> instances: array<Instance>;
@group(1) @binding(1) var<storage, read> materials: array<Material>;
#if LIGHTMAPPED
@group(3) @binding(0) var lightmap_texture: texture_2d<f32>;
@group(3) @binding(1) var lightmap_sampler: sampler;
#endif

struct GBufferOut {
    @location(0) albedo: vec4<f32>,
    @location(1) normal_material: u32,
#if LIGHTMAPS
    @location(2) baked: vec4<f32>,
#endif
}

@fragment
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> GBufferOut {
    var out: GBufferOut;
    out.albedo = vec4<f32>(encode_albedo(instance_base_color(in)), 1.0);
    out.normal_material = pack_normal_material(instance_normal(in, front), in.material);
#if LIGHTMAPPED
    // Bilinear between texel centres, clamped at the atlas border (as `bake::bilinear`).
    out.baked = vec4<f32>(textureSample(lightmap_texture, lightmap_sampler, in.lightmap_uv).rgb, 1.0);
#else
#if LIGHTMAPS
    out.baked = vec4<f32>(0.0);
#endif
#endif
    return out;
}
