// Deferred lighting, naive: every G-buffer sample loops over every light.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"

#include "common/shade_entries.wgsl"

fn shade_pixel(frag: vec4<f32>) -> vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    if !GEOMETRY_ONLY && depth <= 0.0 {
        return sky(frag.xy);
    }
    var sh = begin_shading(px, frag.xy, depth);
    add_every_light(&sh);
    return finish_shading(sh);
}
