// Forward lighting, naive: every rasterised fragment loops over every light.
#include "common/forward.wgsl"

@fragment @early_depth_test(force)
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var sh = forward_shading(in, front);
    add_every_light(&sh);
    return finish_shading(sh);
}

#include "common/fullscreen.wgsl"

// The environment's sky behind every forward method's geometry
// (`passes::forward::ForwardSky`): a full-screen triangle at the cleared depth, tested
// Equal, so only pixels no draw covered run it. Drawn only under ENVIRONMENT.
@fragment @early_depth_test(force)
fn sky_fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return sky(frag.xy);
}
