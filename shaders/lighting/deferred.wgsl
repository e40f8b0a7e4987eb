// Deferred lighting, naive: every G-buffer sample loops over every light.
#include "common/deferred.wgsl"
#include "common/fullscreen.wgsl"

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return shade_pixel(frag);
}

// Straight to the output, tonemapped: for frames whose HDR target nothing reads.
@fragment
fn fs_display(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return vec4<f32>(display_color(as_hdr_stores(shade_pixel(frag).rgb)), 1.0);
}

fn shade_pixel(frag: vec4<f32>) -> vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0);
    if depth <= 0.0 {
        return background();
    }
    var sh = begin_shading(px, frag.xy, depth);
    add_every_light(&sh);
    return finish_shading(sh);
}
