// Depth-aware upsample of the denoised half-resolution AO to the frame: the four
// texels around the pixel, bilinear weights times how alike their depth is to the
// pixel's (relative), the intensity exponent last. Geometry pixels only (early depth
// test); the sky keeps the clear value 1.
#include "common/ao_inputs.wgsl"

@fragment @early_depth_test(force)
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    let half_size = vec2<i32>(textureDimensions(ao_texture));
    // texel h stands for pixel 2h: pixel px lies between texels px/2 and px/2 + 1
    let base = px / 2;
    let f = vec2<f32>(px - base * 2) * 0.5;
    var sum = 0.0;
    var total = 0.0;
    var nearest = 1.0;
    var nearest_gap = 1e30;
    for (var i = 0; i < 4; i += 1) {
        let o = vec2<i32>(i & 1, i >> 1u);
        let tap = textureLoad(ao_texture, min(base + o, half_size - 1), 0);
        let bilinear = select(1.0 - f.x, f.x, o.x == 1) * select(1.0 - f.y, f.y, o.y == 1);
        // reverse-Z depth is 1/distance up to the near plane: the relative gap
        let gap = abs(tap.g - depth) / depth;
        let w = select(0.0, bilinear / (1.0 + gap * gap * 2500.0), tap.g > 0.0);
        sum += w * tap.r;
        total += w;
        if gap < nearest_gap {
            nearest_gap = gap;
            nearest = tap.r;
        }
    }
    let vis = select(nearest, sum / total, total > 0.05);
    return vec4<f32>(pow(clamp(vis, 0.0, 1.0), ao.intensity), 0.0, 0.0, 1.0);
}
