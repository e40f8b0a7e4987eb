// Forward lighting, one pass per light: after a depth pre-pass, a base pass writes
// emissive and ambient light, then every light draws the objects it touches (the
// instance's `list.x` is the light) with depth test Equal, added by blending.
#include "common/forward.wgsl"

@fragment @early_depth_test(force)
fn base_fs(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var sh = forward_shading(in, front);
    return additive_output(sh);
}

@fragment @early_depth_test(force)
fn light_fs(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var sh = forward_shading(in, front);
    sh.color = vec3<f32>(0.0);
    add_light(&sh, in.list.x);
    return additive_output(sh);
}
