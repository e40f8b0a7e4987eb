// G-buffer pass: albedo, packed normal + material ID, reverse-Z depth. Under LIGHTMAPS
// (a frame with lightmaps) also the baked target: rgb lightmap irradiance and a = 1 for
// lightmapped instances (LIGHTMAPPED, drawn de-indexed with per-corner atlas UVs), zero
// for the others. UNTEXTURED: draws of a material without a base colour texture.
#flags BICUBIC LIGHTMAPPED LIGHTMAPS UNTEXTURED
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
#if LIGHTMAPS
    @location(2) baked: vec4<f32>,
#endif
}

@fragment
fn fs(in: VertexOut) -> GBufferOut {
    var out: GBufferOut;
#if UNTEXTURED
    // Draws of untextured materials: the vertex stage encoded the albedo once.
    out.albedo = unpack4x8unorm(in.albedo);
#else
    out.albedo = vec4<f32>(encode_albedo(instance_base_color(in)), 1.0);
#endif
    // Neither normalised nor flipped for back faces: the octahedral encoding divides by
    // the normal's own length, and instance pipelines cull back faces (mirrored
    // instances draw with the opposite winding), so every fragment here faces the
    // camera. Both cost lavapipe more than the rest of this shader.
    out.normal_material = pack_normal_material(in.normal, in.material);
#if LIGHTMAPPED
    out.baked = vec4<f32>(sample_lightmap(in.lightmap_uv), 1.0);
#else
#if LIGHTMAPS
    out.baked = vec4<f32>(0.0);
#endif
#endif
    return out;
}
