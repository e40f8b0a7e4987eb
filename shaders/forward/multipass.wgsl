// Forward lighting, one pass per light: after a depth pre-pass, a base pass writes
// emissive and ambient light, then every light draws the objects it touches (the
// instance's `list.x` is the light) with depth test Equal, added by blending.
#include "common/forward.wgsl"

// Radiance, or under HEATMAP the number of evaluated lights, which adds up under
// blending; the tonemap pass turns the sum into the heat-map colour.
fn pass_output(sh: Shading) -> vec4<f32> {
    flush_counts(sh.evaluated, sh.useful);
#if HEATMAP
    return vec4<f32>(f32(sh.evaluated), 0.0, 0.0, 1.0);
#else
    return vec4<f32>(sh.color, 1.0);
#endif
}

@fragment @early_depth_test(force)
fn base_fs(in: VertexOut, @builtin(front_facing) front: bool, @builtin(sample_mask) coverage: u32) -> @location(0) vec4<f32> {
    var sh = forward_shading(in, front);
    drop_helper_counts(&sh, coverage);
    return pass_output(sh);
}

@fragment @early_depth_test(force)
fn light_fs(in: VertexOut, @builtin(front_facing) front: bool, @builtin(sample_mask) coverage: u32) -> @location(0) vec4<f32> {
    var sh = forward_shading(in, front);
    sh.color = vec3<f32>(0.0);
    add_light(&sh, in.list.x);
    drop_helper_counts(&sh, coverage);
    return pass_output(sh);
}
