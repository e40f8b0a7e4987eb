// Weighted blended OIT's resolve: the weighted average colour of the pixel's layers,
// covering 1 - revealage of the opaque image (blended with SrcAlpha, OneMinusSrcAlpha).
// Pixels no transparent fragment reached (revealage 1) are left as they are.
#include "common/fullscreen.wgsl"

@group(0) @binding(0) var accumulation: texture_2d<f32>;
@group(0) @binding(1) var revealage: texture_2d<f32>;

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(frag.xy);
    let r = textureLoad(revealage, p, 0).r;
    if r >= 1.0 {
        discard;
    }
    let acc = textureLoad(accumulation, p, 0);
    return vec4<f32>(acc.rgb / clamp(acc.a, 1e-5, 5e4), 1.0 - r);
}
