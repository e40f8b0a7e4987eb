// G-buffer pass: albedo, packed normal + material ID, reverse-Z depth.
#include "common/instance.wgsl"
#include "common/gbuffer.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<storage, read> instances: array<Instance>;
@group(1) @binding(1) var<storage, read> materials: array<Material>;

struct GBufferOut {
    @location(0) albedo: vec4<f32>,
    @location(1) normal_material: u32,
}

@fragment
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> GBufferOut {
    var out: GBufferOut;
    out.albedo = vec4<f32>(encode_albedo(instance_base_color(in)), 1.0);
    out.normal_material = pack_normal_material(instance_normal(in, front), in.material);
    return out;
}
