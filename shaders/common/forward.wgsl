// Bindings and the fragment surface shared by the forward passes. Same vertex stage,
// instance and material data as the G-buffer pass; shading is `common/shade.wgsl`.
// Their entry points force the depth test before the shader: the counters (a storage
// write) would otherwise make the driver test late and shade hidden fragments too.
#include "common/instance.wgsl"
#include "common/shade.wgsl"
#include "common/color.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<storage, read> instances: array<Instance>;
@group(1) @binding(3) var<storage, read> materials: array<Material>;
@group(1) @binding(4) var<storage, read> lights: array<Light>;

// The fragment's surface as the deferred methods read it back from the G-buffer: the
// albedo goes through the G-buffer's 8-bit sRGB encoding and the normal through its
// 11+11-bit packing, so forward and deferred differ by nothing but summation order.
// The position is rebuilt from the pixel centre and depth exactly as deferred does.
fn forward_shading(in: VertexOut, front: bool) -> Shading {
    let albedo = decode_albedo(encode_albedo(instance_base_color(in)));
    let packed = pack_normal_material(instance_normal(in, front), in.material);
    return shading_from_surface(albedo, packed, in.clip.xy, in.clip.z);
}
