// Shows one G-buffer channel instead of the lit image.
#include "common/view.wgsl"
#include "common/gbuffer.wgsl"
#include "common/color.wgsl"
#include "common/fullscreen.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var albedo_texture: texture_2d<f32>;
@group(1) @binding(1) var normal_material_texture: texture_2d<u32>;
@group(1) @binding(2) var depth_texture: texture_2d<f32>;
// Screen-space AO; a stand-in unless `view.flags.x` bit 2 says the frame computed it.
@group(1) @binding(3) var ao_texture: texture_2d<f32>;

fn hash_color(id: u32) -> vec3<f32> {
    var h = id * 0x9E3779B9u;
    h = (h ^ (h >> 16u)) * 0x85EBCA6Bu;
    h = h ^ (h >> 13u);
    return vec3<f32>(f32(h & 255u), f32((h >> 8u) & 255u), f32((h >> 16u) & 255u)) / 255.0 * 0.8 + 0.2;
}

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let px = vec2<i32>(frag.xy);
    let depth = textureLoad(depth_texture, px, 0).r;
    // `display` is the value meant to reach the screen, already perceptual.
    var display = vec3<f32>(0.0);
    if depth > 0.0 {
        let packed = textureLoad(normal_material_texture, px, 0).r;
        switch view.debug_view {
            case DEBUG_ALBEDO: {
                display = linear_to_srgb(decode_albedo(textureLoad(albedo_texture, px, 0).rgb));
            }
            case DEBUG_NORMAL: {
                display = unpack_normal(packed) * 0.5 + 0.5;
            }
            case DEBUG_DEPTH: {
                // distance in metres on a log scale: white at the camera, black from 256 m
                let dist = view.camera_position.w / depth;
                display = vec3<f32>(1.0 - clamp(log2(1.0 + dist) / 8.0, 0.0, 1.0));
            }
            case DEBUG_AO: {
                // the visibility itself as the grey level (`reference --aov ao` alike)
                var visibility = 1.0;
                if (view.flags.x & 4u) != 0u {
                    visibility = textureLoad(ao_texture, px, 0).r;
                }
                display = vec3<f32>(visibility);
            }
            default: {
                display = hash_color(unpack_material(packed));
            }
        }
    }
    if !ENCODE_SRGB {
        display = srgb_to_linear(display);
    }
    return vec4<f32>(display, 1.0);
}
