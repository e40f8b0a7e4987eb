// G-buffer pass: albedo, packed normal + material ID, reverse-Z depth.
#include "common/view.wgsl"
#include "common/material.wgsl"
#include "common/gbuffer.wgsl"

struct Instance {
    world_from_object: mat4x4<f32>,
    normal_from_object: mat3x3<f32>,
    // x material ID
    ids: vec4<u32>,
}

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<storage, read> instances: array<Instance>;
@group(1) @binding(1) var<storage, read> materials: array<Material>;
@group(2) @binding(0) var base_color_texture: texture_2d<f32>;
@group(2) @binding(1) var base_color_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @builtin(instance_index) instance: u32,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) @interpolate(flat) material: u32,
}

@vertex
fn vs(v: VertexIn) -> VertexOut {
    let inst = instances[v.instance];
    let world = inst.world_from_object * vec4<f32>(v.position, 1.0);
    var out: VertexOut;
    out.clip = view.clip_from_world * world;
    out.normal = inst.normal_from_object * v.normal;
    out.uv = v.uv;
    out.material = inst.ids.x;
    return out;
}

struct GBufferOut {
    @location(0) albedo: vec4<f32>,
    @location(1) normal_material: u32,
}

@fragment
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> GBufferOut {
    let mat = materials[in.material];
    var base = mat.base_color;
    if mat.params.y > 0.5 {
        base *= textureSample(base_color_texture, base_color_sampler, in.uv);
    }
    var n = normalize(in.normal);
    if !front {
        n = -n;
    }
    var out: GBufferOut;
    out.albedo = vec4<f32>(base.rgb, 1.0);
    out.normal_material = pack_normal_material(n, in.material);
    return out;
}
