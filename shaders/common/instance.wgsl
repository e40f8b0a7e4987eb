// The instance vertex stage and base-colour lookup shared by the G-buffer and forward
// passes. The includer declares `view`, `instances` and `materials`.
#flags LIGHTMAPPED
#include "common/view.wgsl"
#include "common/material.wgsl"
#include "common/gbuffer.wgsl"

struct Instance {
    world_from_object: mat4x4<f32>,
    normal_from_object: mat3x3<f32>,
    // x material ID; yz pass-specific (see `VertexOut::list`)
    ids: vec4<u32>,
}

@group(2) @binding(0) var base_color_texture: texture_2d<f32>;
@group(2) @binding(1) var base_color_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
#if LIGHTMAPPED
    // atlas UV of this triangle corner (lightmapped instances are drawn de-indexed)
    @location(3) lightmap_uv: vec2<f32>,
#endif
    // The instance (`Instance`) as per-instance attributes.
    @location(8) world_0: vec4<f32>,
    @location(9) world_1: vec4<f32>,
    @location(10) world_2: vec4<f32>,
    @location(11) world_3: vec4<f32>,
    @location(12) normal_0: vec4<f32>,
    @location(13) normal_1: vec4<f32>,
    @location(14) normal_2: vec4<f32>,
    @location(15) ids: vec4<u32>,
}

struct VertexOut {
    // invariant: passes that draw the same geometry twice (depth pre-pass, then
    // depth-equal shading) must get bit-identical depth
    @invariant @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) @interpolate(flat) material: u32,
    // the instance's `ids.yz`: a light list (first, count) or a light index, for the
    // forward passes that use them
    @location(3) @interpolate(flat) list: vec2<u32>,
#if LIGHTMAPPED
    @location(4) lightmap_uv: vec2<f32>,
#endif
    // The material's base colour (one material per draw, so flat): rgb linear, a 1 when
    // a base colour texture multiplies it. Looked up per vertex rather than per fragment.
    @location(5) @interpolate(flat) base_color: vec4<f32>,
    // `encode_albedo(base_color.rgb)`, packed as the G-buffer's Rgba8Unorm stores it
    // (exact: the encoding rounds to k / 255): what it stores for untextured materials.
    // One varying rather than three.
    @location(6) @interpolate(flat) albedo: u32,
}

@vertex
fn vs(v: VertexIn) -> VertexOut {
    // Camera-relative before projecting (the translation minus the camera first), so
    // positions far from the origin keep their precision, as the shadow maps' do.
    let m = mat4x4<f32>(v.world_0, v.world_1, v.world_2, v.world_3);
    let rel = (m * vec4<f32>(v.position, 0.0)).xyz + (m[3].xyz - view.camera_position.xyz);
    let vp = to_view_space(view, rel);
    var out: VertexOut;
    // Reverse-Z, infinite far: z_clip = near, w = -z_view.
    out.clip = vec4<f32>(vp.x * view.projection.x, vp.y * view.projection.y, view.camera_position.w, -vp.z);
    out.normal = mat3x3<f32>(v.normal_0.xyz, v.normal_1.xyz, v.normal_2.xyz) * v.normal;
    out.uv = v.uv;
    out.material = v.ids.x;
    out.list = v.ids.yz;
#if LIGHTMAPPED
    out.lightmap_uv = v.lightmap_uv;
#endif
    let mat = materials[v.ids.x];
    out.base_color = vec4<f32>(mat.base_color.rgb, mat.params.y);
    out.albedo = pack4x8unorm(vec4<f32>(encode_albedo(mat.base_color.rgb), 1.0));
    return out;
}

// Linear base colour, textured where the material has a texture.
fn instance_base_color(in: VertexOut) -> vec3<f32> {
    var base = in.base_color.rgb;
    if in.base_color.a > 0.5 {
        base *= textureSample(base_color_texture, base_color_sampler, in.uv).rgb;
    }
    return base;
}

// Unit shading normal, facing the viewer on back faces.
fn instance_normal(in: VertexOut, front: bool) -> vec3<f32> {
    let n = normalize(in.normal);
    return select(-n, n, front);
}
