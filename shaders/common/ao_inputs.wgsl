// What both SSAO passes read: the view, the G-buffer's depth and normal, the AO
// parameters (`render::passes::ssao::AoParams`) and the other pass's AO image.
#include "common/view.wgsl"
#include "common/gbuffer.wgsl"
#include "common/fullscreen.wgsl"

struct AoParams {
    // world-space distance R within which geometry occludes (`frame::AmbientOcclusion`)
    radius: f32,
    // the distance over which a sample's occlusion fades out, ending at R
    falloff: f32,
    // exponent on the visibility
    intensity: f32,
    // the weight of this frame's search against the accumulated history (1: no history)
    history_weight: f32,
    slices: u32,
    steps: u32,
    // frames accumulated so far: rotates the slice and step pattern
    frame: u32,
    pad0: u32,
}

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var depth_texture: texture_2d<f32>;
@group(1) @binding(1) var normal_material_texture: texture_2d<u32>;
@group(1) @binding(2) var<uniform> ao: AoParams;
@group(1) @binding(3) var ao_texture: texture_2d<f32>;

const AO_PI: f32 = 3.14159265358979;
const AO_HALF_PI: f32 = 1.57079632679490;

// View-space position of pixel `px` (depth > 0).
fn ao_position(px: vec2<i32>, depth: f32) -> vec3<f32> {
    return view_position_from_depth(view, vec2<f32>(px) + 0.5, depth);
}

// View-space unit normal of pixel `px`.
fn ao_normal(px: vec2<i32>) -> vec3<f32> {
    let n = unpack_normal(textureLoad(normal_material_texture, px, 0).r);
    return normalize((view.view_from_world * vec4<f32>(n, 0.0)).xyz);
}
