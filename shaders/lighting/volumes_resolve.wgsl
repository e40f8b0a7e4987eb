// Deferred-volumes: the f32 accumulation target, rounded once into the f16 HDR target
// (as the single-pass methods round their f32 sum once).
#include "common/fullscreen.wgsl"

@group(1) @binding(0) var accumulation: texture_2d<f32>;

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return textureLoad(accumulation, vec2<i32>(frag.xy), 0);
}
