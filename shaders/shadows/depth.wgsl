#flags ALPHA_MASK
// Shadow-map depth pass: the casters of one light's map (a spot light, a point-light face
// or a cascade) drawn into its block of the shadow atlas. Positions are made
// camera-relative before the projection, like the lighting passes see them, which keeps
// precision far from the origin.

struct ShadowView {
    // camera-relative position (w = 1) to the map's reverse-Z clip space
    clip_from_camera: mat4x4<f32>,
    // xyz camera position in world space
    camera: vec4<f32>,
}

@group(0) @binding(0) var<uniform> shadow_view: ShadowView;
@group(0) @binding(1) var<storage, read> casters: array<mat4x4<f32>>;
// Per map, the caster-buffer slots of the instances in its frustum: the instance index
// of a draw picks one.
@group(0) @binding(2) var<storage, read> caster_ids: array<u32>;

fn caster_clip(position: vec3<f32>, instance: u32) -> vec4<f32> {
    let m = casters[caster_ids[instance]];
    let rel = (m * vec4<f32>(position, 0.0)).xyz + (m[3].xyz - shadow_view.camera.xyz);
    return shadow_view.clip_from_camera * vec4<f32>(rel, 1.0);
}

// The far depth (0, reverse-Z) over the viewport: clears one block of a page before its
// map is drawn, leaving the other blocks as they are.
@vertex
fn vs_clear(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

@vertex
fn vs(@location(0) position: vec3<f32>, @builtin(instance_index) instance: u32) -> @builtin(position) vec4<f32> {
    return caster_clip(position, instance);
}

#if ALPHA_MASK
// Alpha-tested casters (`AlphaMode::Mask`, and `Blend` drawn as a 0.5 mask): the material's
// base colour alpha through TEXCOORD_0, its texture transform and sampler, as the G-buffer
// tests it. Group 1 is the instance pipelines' material group.
#include "common/material.wgsl"
@group(1) @binding(0) var base_color_texture: texture_2d<f32>;
@group(1) @binding(1) var base_color_sampler: sampler;
@group(1) @binding(10) var<uniform> maps: MaterialMaps;

struct MaskedOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
}

@vertex
fn vs_masked(@location(0) position: vec3<f32>, @location(2) uv: vec2<f32>, @builtin(instance_index) instance: u32) -> MaskedOut {
    let slot = maps.slots[0];
    let t = vec3<f32>(uv, 1.0);
    return MaskedOut(caster_clip(position, instance), vec2<f32>(dot(slot.row0.xyz, t), dot(slot.row1.xyz, t)));
}

@fragment
fn fs_masked(in: MaskedOut) {
    var alpha = maps.base_color.a;
    if maps.slots[0].row1.w > 0.5 {
        alpha *= textureSample(base_color_texture, base_color_sampler, in.uv).a;
    }
    if alpha < maps.emissive_cutoff.a {
        discard;
    }
}
#endif
