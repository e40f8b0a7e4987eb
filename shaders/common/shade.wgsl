// Shading shared by every lighting method, forward and deferred: a `Shading` built from a
// surface (albedo, packed normal + material ID, pixel position and depth), the per-light
// step, and the value written out. The includer declares `view`, `materials` and `lights`.
#flags ENVIRONMENT HEATMAP LIGHTMAPS LIGHT_UBO LIGHT_WINDOWS NO_LIGHTS POINT_LIGHTS_ONLY PROBES SHADOWS
#include "common/view.wgsl"
#include "common/material.wgsl"
#include "common/gbuffer.wgsl"
#include "common/brdf.wgsl"
#include "common/lights.wgsl"
#include "common/counters.wgsl"
#if SHADOWS
#include "common/shadows.wgsl"
#endif
#if ENVIRONMENT
#include "common/environment.wgsl"
#endif
#if PROBES
#include "common/probes.wgsl"
#endif

// Light `i`'s shading fields, one at a time so that drivers with real branches load
// only what a light needs. Frames with at most LIGHT_UBO_CAPACITY lights read the
// uniform copy: SIMD drivers gather uniform-buffer elements far faster than storage.
#if LIGHT_UBO
@group(0) @binding(3) var<uniform> light_table: LightTable;

fn light_position_range(i: u32) -> vec4<f32> {
    return light_table.lights[i].position_range;
}
fn light_radiance_type(i: u32) -> vec4<f32> {
    return light_table.lights[i].radiance_type;
}
fn light_direction_cos_outer(i: u32) -> vec4<f32> {
    return light_table.lights[i].direction_cos_outer;
}
fn light_params(i: u32) -> vec4<f32> {
    return light_table.lights[i].params;
}
#else
#if LIGHT_WINDOWS
// The first of the uniform light windows (`common/list_shade.wgsl`).
@group(0) @binding(3) var<uniform> light_table: LightTable;
#endif
fn light_position_range(i: u32) -> vec4<f32> {
    return lights[i].position_range;
}
fn light_radiance_type(i: u32) -> vec4<f32> {
    return lights[i].radiance_type;
}
fn light_direction_cos_outer(i: u32) -> vec4<f32> {
    return lights[i].direction_cos_outer;
}
fn light_params(i: u32) -> vec4<f32> {
    return lights[i].params;
}
#endif

struct Shading {
    s: Surface,
    // camera-relative position
    p: vec3<f32>,
    color: vec3<f32>,
    evaluated: u32,
    useful: u32,
    // pixel position (per-pixel rotation of shadow filter taps)
    frag: vec2<f32>,
}

// Ambient occlusion of the pixel being shaded (1: none): it scales the ambient stand-in
// here and the baked light in `apply_baked`. A private variable, so `Shading` stays as
// other features extend it.
var<private> shading_occlusion: f32 = 1.0;
// Screen-space ambient occlusion of the pixel (1: none), set by the deferred passes
// before `shading_from_surface`; it multiplies the material's occlusion.
var<private> screen_occlusion: f32 = 1.0;

// The surface at pixel `frag_xy` with reverse-Z `depth` (> 0) as the G-buffer stores it:
// `albedo` linear base colour, `occlusion`, `rm` perceptual roughness and metallic,
// unit normal `n`, `material` ID; emission and ambient light already added. An unlit
// material's base colour is its radiance (`KHR_materials_unlit`): lights, ambient and
// emission add nothing to it.
fn shading_from_surface(albedo: vec3<f32>, occlusion: f32, rm: vec2<f32>, n: vec3<f32>, material: u32, frag_xy: vec2<f32>, depth: f32) -> Shading {
    let mat = materials[min(material, view.material_count - 1u)];
    let p = camera_relative_position(view, view_position_from_depth(view, frag_xy, depth));
    var s = make_surface(albedo, rm.y, rm.x, n, normalize(-p));
    shading_occlusion = occlusion * screen_occlusion;
#if PROBES
    // The probes' image-based light, falling back to the environment or the ambient.
    let probe = probe_light(s, p + view.camera_position.xyz, shading_occlusion);
    var color = mat.emissive_roughness.rgb + probe.diffuse + probe.specular;
#else
#if ENVIRONMENT
    // The environment's image-based light replaces the uniform ambient stand-in.
    var color = mat.emissive_roughness.rgb + environment_light(s, shading_occlusion);
#else
    var color = mat.emissive_roughness.rgb + s.diffuse_color * view.ambient_exposure.rgb * shading_occlusion;
#endif
#endif
    if mat.params.z > 0.5 {
        color = albedo;
        s.diffuse_color = vec3<f32>(0.0);
        s.diffuse_over_pi = vec3<f32>(0.0);
        s.f0 = vec3<f32>(0.0);
    }
    return Shading(s, p, color, 0u, 0u, frag_xy);
}

// Light `i`'s shading fields.
fn shade_light(i: u32) -> ShadeLight {
    return ShadeLight(light_position_range(i), light_radiance_type(i), light_direction_cos_outer(i), light_params(i));
}

// Evaluates light `i`.
fn add_light(sh: ptr<function, Shading>, i: u32) {
    add_light_with(sh, i, shade_light(i));
}

// Evaluates light `i`, whose shading fields are `light` (loaded by the caller: from the
// uniform table, a uniform window of it, or the storage buffer; fields the code below
// does not use are never loaded). No spot or directional code under
// POINT_LIGHTS_ONLY. The arithmetic is `light_incidence`'s (lights.wgsl), reusing `d`.
// Under SHADOWS its shadow map's visibility multiplies in, so every method gets shadows.
fn add_light_with(sh: ptr<function, Shading>, i: u32, light: ShadeLight) {
#if LIGHTMAPS
    if shading_lightmapped && light.params.y > 0.5 {
        return;
    }
#endif
    (*sh).evaluated += 1u;
    let pr = light.position_range;
    let d = pr.xyz - (*sh).p;
    let d2 = dot(d, d);
#if POINT_LIGHTS_ONLY
#if SHADOWS
    if d2 >= pr.w * pr.w {
        return;
    }
    add_light_in_range(sh, i, light, d, d2);
#else
    // Without branches: a SIMD driver runs a branch's code for every lane anyway, and
    // the range window and the clamped cosine are exactly zero where the early exits
    // would have left the light out.
    (*sh).useful += select(0u, 1u, d2 < pr.w * pr.w);
    let dist2 = max(d2, 1e-8);
    let irradiance = light.radiance_type.rgb * (range_window(dist2, pr.w) / max(dist2, 1e-4));
    (*sh).color += brdf_cos_unbranched((*sh).s, d * inverseSqrt(dist2)) * irradiance;
#endif
#else
    if d2 >= pr.w * pr.w {
        return;
    }
    add_light_in_range(sh, i, light, d, d2);
#endif
}

fn add_light_in_range(sh: ptr<function, Shading>, i: u32, light: ShadeLight, d: vec3<f32>, d2: f32) {
    let pr = light.position_range;
    let rt = light.radiance_type;
    let ty = bitcast<u32>(rt.w);
#if POINT_LIGHTS_ONLY
    let dist2 = max(d2, 1e-8);
    let l = d * inverseSqrt(dist2);
    var irradiance = rt.rgb * (range_window(dist2, pr.w) / max(dist2, 1e-4));
#else
    var l: vec3<f32>;
    var irradiance = rt.rgb;
    if ty == LIGHT_DIRECTIONAL {
        l = -light.direction_cos_outer.xyz;
    } else {
        let dist2 = max(d2, 1e-8);
        l = d * inverseSqrt(dist2);
        var atten = range_window(dist2, pr.w) / max(dist2, 1e-4);
        if ty == LIGHT_SPOT {
            let dc = light.direction_cos_outer;
            let cos_axis = dot(-l, dc.xyz);
            if cos_axis <= dc.w {
                return;
            }
            let cos_inner = light.params.x;
            let t = clamp((cos_axis - dc.w) / max(cos_inner - dc.w, 1e-4), 0.0, 1.0);
            atten *= t * t;
        }
        irradiance *= atten;
    }
#endif
    // Inside the light's volume: this evaluation can contribute.
    (*sh).useful += 1u;
#if SHADOWS
    // Facing away, the light adds nothing: no shadow lookup.
    if dot((*sh).s.n, l) <= 0.0 {
        return;
    }
    irradiance *= shadow_visibility(*sh, pr.xyz, ty, i, l);
#endif
    (*sh).color += brdf_cos((*sh).s, l) * irradiance;
}

// Every light of the frame, four per iteration: lavapipe (Mesa's llvmpipe) ends all
// loops of a shader invocation after 65,535 iterations in total, silently, so one
// light per iteration would drop every light past that count.
fn add_every_light(sh: ptr<function, Shading>) {
#if NO_LIGHTS
    // No loop: lavapipe would run the first iteration's four evaluations anyway.
#else
    let n = view.light_count;
    if n == 0u {
        return;
    }
    // The exit test at the end: see `list_shade.wgsl`.
    var i = 0u;
    loop {
        add_light(sh, i);
        if i + 1u < n {
            add_light(sh, i + 1u);
        }
        if i + 2u < n {
            add_light(sh, i + 2u);
        }
        if i + 3u < n {
            add_light(sh, i + 3u);
        }
        continuing {
            i += 4u;
            break if i >= n;
        }
    }
#endif
}

#if LIGHTMAPS
// Lightmaps. Set by `apply_baked` for a pixel whose light came from a lightmap:
// `add_light` then skips the lights baked into it. A private (per-invocation) variable
// rather than a `Shading` field, so the struct stays as other features extend it.
var<private> shading_lightmapped: bool = false;

fn light_is_baked_here(i: u32) -> bool {
    return shading_lightmapped && light_params(i).y > 0.5;
}

// `baked` as the G-buffer's baked target holds it: rgb irradiance E, a 1 where the
// pixel is lightmapped. There the baked (direct + indirect) diffuse light
// diffuse_color / pi * E replaces the ambient stand-in; emission stays.
fn apply_baked(sh: ptr<function, Shading>, baked: vec4<f32>, packed: u32) {
    if baked.a < 0.5 {
        return;
    }
    shading_lightmapped = true;
    let mat = materials[min(unpack_material(packed), view.material_count - 1u)];
    (*sh).color = mat.emissive_roughness.rgb + (*sh).s.diffuse_color * baked.rgb / PI * shading_occlusion;
#if PROBES
    // The lightmap holds the diffuse light; the probes add their specular.
    (*sh).color += probe_light((*sh).s, (*sh).p + view.camera_position.xyz, shading_occlusion).specular;
#else
#if ENVIRONMENT
    // The lightmap holds the diffuse light; the environment adds its specular.
    let s = (*sh).s;
    (*sh).color += environment_specular(s, environment_specular_albedo(s), shading_occlusion);
#endif
#endif
}
#endif

// The value a lighting pass writes: radiance, or the heat map of evaluated lights.
fn finish_shading(sh: Shading) -> vec4<f32> {
    flush_counts(sh.evaluated, sh.useful);
#if HEATMAP
    return vec4<f32>(heat_color(sh.evaluated), 1.0);
#else
    return vec4<f32>(sh.color, 1.0);
#endif
}

// What an additive pass (light volumes, forward multipass) writes: radiance, or under
// HEATMAP the number of evaluated lights, which adds up under blending; the tonemap
// pass turns the sum into the heat-map colour.
fn additive_output(sh: Shading) -> vec4<f32> {
    flush_counts(sh.evaluated, sh.useful);
#if HEATMAP
    return vec4<f32>(f32(sh.evaluated), 0.0, 0.0, 1.0);
#else
    return vec4<f32>(sh.color, 1.0);
#endif
}

// What a pixel without geometry at `frag` shows: the environment along the pixel's ray
// when the frame has one, otherwise the uniform background.
fn sky(frag: vec2<f32>) -> vec4<f32> {
#if ENVIRONMENT
#if HEATMAP
    return background();
#else
    let d = normalize((view.world_from_view * vec4<f32>(view_ray(view, frag), 0.0)).xyz);
    return vec4<f32>(environment_sky(d), 1.0);
#endif
#else
    return background();
#endif
}

fn background() -> vec4<f32> {
#if HEATMAP
    return vec4<f32>(0.0, 0.0, 0.0, 1.0);
#else
    return vec4<f32>(view.background.rgb, 1.0);
#endif
}
