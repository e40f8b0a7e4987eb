// HDR radiance to display: exposure, the view's tonemap, sRGB (by the target format or here).
#flags HEAT_COUNTS
#include "common/view.wgsl"
#include "common/fullscreen.wgsl"
#include "common/counters.wgsl"

@group(0) @binding(0) var<uniform> view: View;
#include "common/display.wgsl"
@group(1) @binding(0) var hdr_texture: texture_2d<f32>;

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let hdr = textureLoad(hdr_texture, vec2<i32>(frag.xy), 0).rgb;
    // The heat map is already a display colour.
    var c = hdr;
#if HEAT_COUNTS
    // deferred-volumes sums evaluated lights into red; colour them here
    c = heat_color(u32(round(hdr.r)));
#endif
    if view.debug_view != DEBUG_LIGHT_HEATMAP {
        c = tonemap(hdr * view.ambient_exposure.a, view.tonemap);
    }
    return vec4<f32>(encode_output(c), 1.0);
}
