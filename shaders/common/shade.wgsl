// Shading shared by every lighting method, forward and deferred: a `Shading` built from a
// surface (albedo, packed normal + material ID, pixel position and depth), the per-light
// step, and the value written out. The includer declares `view`, `materials` and `lights`.
#include "common/view.wgsl"
#include "common/material.wgsl"
#include "common/gbuffer.wgsl"
#include "common/brdf.wgsl"
#include "common/lights.wgsl"
#include "common/counters.wgsl"
#if SHADOWS
#include "common/shadows.wgsl"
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

// The surface at pixel `frag_xy` with reverse-Z `depth` (> 0), `packed` as the G-buffer
// stores normal and material ID; emissive and ambient light already added.
fn shading_from_surface(albedo: vec3<f32>, packed: u32, frag_xy: vec2<f32>, depth: f32) -> Shading {
    let mat = materials[min(unpack_material(packed), view.material_count - 1u)];
    let p = camera_relative_position(view, view_position_from_depth(view, frag_xy, depth));
    let s = make_surface(albedo, mat.params.x, mat.emissive_roughness.a, unpack_normal(packed), normalize(-p));
    return Shading(s, p, mat.emissive_roughness.rgb + s.diffuse_color * view.ambient_exposure.rgb, 0u, 0u, frag_xy);
}

// Evaluates light `i`; only its position is loaded when the pixel is out of range.
// Under SHADOWS its shadow map's visibility multiplies in, so every method gets shadows.
fn add_light(sh: ptr<function, Shading>, i: u32) {
    (*sh).evaluated += 1u;
    let pr = lights[i].position_range;
    let d = pr.xyz - (*sh).p;
    if dot(d, d) >= pr.w * pr.w {
        return;
    }
    let light = lights[i];
    if bitcast<u32>(light.radiance_type.w) == LIGHT_SPOT && dot(-normalize(d), light.direction_cos_outer.xyz) <= light.direction_cos_outer.w {
        return;
    }
    // Inside the light's volume: this evaluation can contribute.
    (*sh).useful += 1u;
    let inc = light_incidence(light, (*sh).p);
#if SHADOWS
    // Facing away, the light adds nothing: no shadow lookup.
    if dot((*sh).s.n, inc.l) <= 0.0 {
        return;
    }
    let visibility = shadow_visibility(*sh, light, i, inc.l);
    (*sh).color += brdf_cos((*sh).s, inc.l) * (inc.irradiance * visibility);
#else
    (*sh).color += brdf_cos((*sh).s, inc.l) * inc.irradiance;
#endif
}

// The value a lighting pass writes: radiance, or the heat map of evaluated lights.
fn finish_shading(sh: Shading) -> vec4<f32> {
    flush_counts(sh.evaluated, sh.useful);
#if HEATMAP
    return vec4<f32>(heat_color(sh.evaluated), 1.0);
#else
    return vec4<f32>(sh.color, 1.0);
#endif
}

fn background() -> vec4<f32> {
#if HEATMAP
    return vec4<f32>(0.0, 0.0, 0.0, 1.0);
#else
    return vec4<f32>(view.background.rgb, 1.0);
#endif
}
