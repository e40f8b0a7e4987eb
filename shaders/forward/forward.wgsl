// Forward lighting, naive: every rasterised fragment loops over every light.
#include "common/forward.wgsl"

@fragment @early_depth_test(force)
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var sh = forward_shading(in, front);
    add_every_light(&sh);
    return finish_shading(sh);
}
