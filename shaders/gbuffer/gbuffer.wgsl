// G-buffer pass: albedo + occlusion, packed (mapped) normal + material ID, roughness +
// metallic, reverse-Z depth. Under LIGHTMAPS (a frame with lightmaps) also the baked
// target: rgb lightmap irradiance and a = 1 for lightmapped instances (LIGHTMAPPED, drawn
// de-indexed with per-corner atlas UVs), zero for the others. Without MAPS (untextured
// materials) every value comes flat from the vertex stage.
// EMISSION: the frame has the emission target (textured emitters write it, others zero).
#flags BICUBIC LIGHTMAPPED LIGHTMAPS MAPS ALPHA_MASK EMISSION
#include "common/instance.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<storage, read> instances: array<Instance>;
@group(1) @binding(1) var<storage, read> materials: array<Material>;
#if LIGHTMAPPED
@group(3) @binding(0) var lightmap_texture: texture_2d<f32>;
@group(3) @binding(1) var lightmap_sampler: sampler;

#if BICUBIC
// Cubic B-spline over the 4 x 4 texels around `uv` from four bilinear taps placed
// between each pair of texels by the weights' ratio (as `bake::bicubic`).
fn sample_lightmap(uv: vec2<f32>) -> vec3<f32> {
    let size = vec2<f32>(textureDimensions(lightmap_texture));
    let q = uv * size - 0.5;
    let i = floor(q);
    let t = q - i;
    let t2 = t * t;
    let t3 = t2 * t;
    let w0 = (1.0 - t) * (1.0 - t) * (1.0 - t) / 6.0;
    let w1 = (4.0 - 6.0 * t2 + 3.0 * t3) / 6.0;
    let w2 = (1.0 + 3.0 * t + 3.0 * t2 - 3.0 * t3) / 6.0;
    let w3 = t3 / 6.0;
    let g0 = w0 + w1;
    let g1 = w2 + w3;
    // Tap positions in texel units (texel k's centre is k + 0.5).
    let p0 = (i - 1.0 + w1 / g0 + 0.5) / size;
    let p1 = (i + 1.0 + w3 / g1 + 0.5) / size;
    let s = lightmap_sampler;
    return g0.y * (g0.x * textureSample(lightmap_texture, s, vec2<f32>(p0.x, p0.y)).rgb
                 + g1.x * textureSample(lightmap_texture, s, vec2<f32>(p1.x, p0.y)).rgb)
         + g1.y * (g0.x * textureSample(lightmap_texture, s, vec2<f32>(p0.x, p1.y)).rgb
                 + g1.x * textureSample(lightmap_texture, s, vec2<f32>(p1.x, p1.y)).rgb);
}
#else
// Bilinear between texel centres, clamped at the atlas border (as `bake::bilinear`).
fn sample_lightmap(uv: vec2<f32>) -> vec3<f32> {
    return textureSample(lightmap_texture, lightmap_sampler, uv).rgb;
}
#endif
#endif

struct GBufferOut {
    @location(0) albedo: vec4<f32>,
    @location(1) normal_material: u32,
    @location(2) surface: vec4<f32>,
#if LIGHTMAPS
    @location(3) baked: vec4<f32>,
#endif
#if EMISSION
    @location(4) emission: vec4<f32>,
#endif
}

@fragment
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> GBufferOut {
    var out: GBufferOut;
#if MAPS
    let s = instance_surface(in, front);
#if ALPHA_MASK
    if s.base.a < maps.emissive_cutoff.a {
        discard;
    }
#endif
    out.albedo = vec4<f32>(encode_albedo(s.base.rgb), s.occlusion);
    out.normal_material = pack_normal_material(s.normal, in.material);
    out.surface = vec4<f32>(s.roughness, s.metallic, 0.0, 0.0);
#if EMISSION
    out.emission = vec4<f32>(s.emission, 1.0);
#endif
#else
    // Untextured draws: the vertex stage encoded albedo, roughness and metallic once.
    // The normal is neither normalised (the octahedral encoding divides by its own
    // length) nor flipped unless the material is double-sided: single-sided pipelines
    // cull back faces (mirrored instances draw with the opposite winding). Both cost
    // lavapipe more than the rest of this shader.
    out.albedo = unpack4x8unorm(in.albedo);
    out.normal_material = pack_normal_material(select(-in.normal, in.normal, front), in.material);
    out.surface = unpack4x8unorm(in.roughness_metallic);
#if EMISSION
    out.emission = vec4<f32>(0.0);
#endif
#endif
#if LIGHTMAPPED
    out.baked = vec4<f32>(sample_lightmap(in.lightmap_uv), 1.0);
#else
#if LIGHTMAPS
    out.baked = vec4<f32>(0.0);
#endif
#endif
    return out;
}
