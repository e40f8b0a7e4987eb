// The instance vertex stage and material evaluation shared by the G-buffer and forward
// passes. The includer declares `view`, `instances` and `materials`. MAPS: draws of
// textured (or alpha-tested) materials, which sample the material's maps (group 2) and
// read tangents and the second UV set from vertex buffer 2.
#flags LIGHTMAPPED MAPS ALPHA_MASK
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
#if MAPS
@group(2) @binding(2) var metallic_roughness_texture: texture_2d<f32>;
@group(2) @binding(3) var metallic_roughness_sampler: sampler;
@group(2) @binding(4) var normal_texture: texture_2d<f32>;
@group(2) @binding(5) var normal_sampler: sampler;
@group(2) @binding(6) var occlusion_texture: texture_2d<f32>;
@group(2) @binding(7) var occlusion_sampler: sampler;
@group(2) @binding(8) var emissive_texture: texture_2d<f32>;
@group(2) @binding(9) var emissive_sampler: sampler;
@group(2) @binding(10) var<uniform> maps: MaterialMaps;
#endif

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
#if LIGHTMAPPED
    // atlas UV of this triangle corner (lightmapped instances are drawn de-indexed)
    @location(3) lightmap_uv: vec2<f32>,
#else
#if MAPS
    // vertex buffer 2: MikkTSpace tangent (w the bitangent sign; zero without one), UV set 1
    @location(4) tangent: vec4<f32>,
    @location(5) uv1: vec2<f32>,
#endif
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
    // The material's base colour factor (one material per draw, so flat): rgb linear, a
    // its alpha. Looked up per vertex rather than per fragment.
    @location(5) @interpolate(flat) base_color: vec4<f32>,
    // `encode_albedo(base_color.rgb)`, packed as the G-buffer's Rgba8Unorm stores it
    // (exact: the encoding rounds to k / 255): what it stores for untextured materials.
    // One varying rather than three.
    @location(6) @interpolate(flat) albedo: u32,
    // The material's perceptual roughness and metallic, packed as the G-buffer's surface
    // target stores them (untextured draws write it as it is).
    @location(7) @interpolate(flat) roughness_metallic: u32,
#if MAPS
    @location(8) tangent: vec4<f32>,
    @location(9) uv1: vec2<f32>,
#endif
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
    out.base_color = mat.base_color;
    out.albedo = pack4x8unorm(vec4<f32>(encode_albedo(mat.base_color.rgb), 1.0));
    out.roughness_metallic = pack4x8unorm(vec4<f32>(mat.emissive_roughness.a, mat.params.x, 0.0, 0.0));
#if MAPS
#if LIGHTMAPPED
    // De-indexed lightmapped corners carry no tangents: their normal maps are not applied.
    out.tangent = vec4<f32>(0.0);
    out.uv1 = v.uv;
#else
    // Tangents transform with the object (they lie in the surface), not as normals.
    // A mirroring transform flips cross(N, T): the bitangent sign flips with it.
    let linear = mat3x3<f32>(m[0].xyz, m[1].xyz, m[2].xyz);
    out.tangent = vec4<f32>(linear * v.tangent.xyz, v.tangent.w * select(1.0, -1.0, determinant(linear) < 0.0));
    out.uv1 = v.uv1;
#endif
#endif
    return out;
}

// A material evaluated at a fragment (`scene::material::evaluate` on the CPU).
struct SurfaceSample {
    // linear base colour, alpha
    base: vec4<f32>,
    // unit shading normal facing the viewer
    normal: vec3<f32>,
    roughness: f32,
    metallic: f32,
    occlusion: f32,
    // emission the material table does not hold (emissive textures); the table's is
    // added by the shading
    emission: vec3<f32>,
}

#if MAPS
fn slot_uv(slot: TextureSlot, in: VertexOut) -> vec2<f32> {
    let uv = vec3<f32>(select(in.uv, in.uv1, slot.row0.w > 0.5), 1.0);
    return vec2<f32>(dot(slot.row0.xyz, uv), dot(slot.row1.xyz, uv));
}

fn instance_surface(in: VertexOut, front: bool) -> SurfaceSample {
    var s: SurfaceSample;
    s.base = maps.base_color;
    if maps.slots[0].row1.w > 0.5 {
        s.base *= textureSample(base_color_texture, base_color_sampler, slot_uv(maps.slots[0], in));
    }
    s.metallic = maps.factors.x;
    s.roughness = maps.factors.y;
    if maps.slots[1].row1.w > 0.5 {
        let mr = textureSample(metallic_roughness_texture, metallic_roughness_sampler, slot_uv(maps.slots[1], in));
        s.metallic *= mr.b;
        s.roughness *= mr.g;
    }
    // N, T and B all flip on back faces (double-sided materials).
    let side = select(-1.0, 1.0, front);
    var n = normalize(in.normal) * side;
    if maps.slots[2].row1.w > 0.5 {
        // Sampled in uniform control flow; applied where the vertex has a tangent.
        let texel = textureSample(normal_texture, normal_sampler, slot_uv(maps.slots[2], in)).xyz;
        let t_raw = in.tangent.xyz - n * dot(n, in.tangent.xyz);
        if dot(t_raw, t_raw) > 1e-12 {
            let t = normalize(t_raw);
            let b = cross(n, t) * select(-1.0, 1.0, in.tangent.w >= 0.0);
            let ts = vec3<f32>((texel.xy * 2.0 - 1.0) * maps.factors.z, texel.z * 2.0 - 1.0);
            let mapped = t * ts.x + b * ts.y + n * ts.z;
            if dot(mapped, mapped) > 1e-12 {
                n = normalize(mapped);
            }
        }
    }
    s.normal = n;
    s.occlusion = 1.0;
    if maps.slots[3].row1.w > 0.5 {
        let ao = textureSample(occlusion_texture, occlusion_sampler, slot_uv(maps.slots[3], in)).r;
        s.occlusion = 1.0 + maps.factors.w * (ao - 1.0);
    }
    s.emission = vec3<f32>(0.0);
    if maps.slots[4].row1.w > 0.5 {
        s.emission = maps.emissive_cutoff.rgb
            * textureSample(emissive_texture, emissive_sampler, slot_uv(maps.slots[4], in)).rgb;
    }
    return s;
}
#else
fn instance_surface(in: VertexOut, front: bool) -> SurfaceSample {
    let rm = unpack4x8unorm(in.roughness_metallic);
    return SurfaceSample(in.base_color, instance_normal(in, front), rm.x, rm.y, 1.0, vec3<f32>(0.0));
}
#endif

// Unit shading normal, facing the viewer on back faces.
fn instance_normal(in: VertexOut, front: bool) -> vec3<f32> {
    let n = normalize(in.normal);
    return select(-n, n, front);
}
