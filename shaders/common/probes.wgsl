// Image-based light from the frame's reflection probes (`src/probes.rs`, captured and
// prefiltered by `src/render/passes/probes.rs`), bindings 20 and 21 of the view group.
// Each probe's cube (layer `i` of the cube array, mips as the environment's: perceptual
// roughness r reads mip r * last_mip; alpha the sky visibility)
// is read towards where the reflected ray leaves the probe's proxy box or sphere
// (parallax correction) and weighted by the influence volume, fading over the blend
// distance; probes are taken in order until their weights reach 1, and what is left
// goes to the environment map (ENVIRONMENT) or the uniform ambient. Only variants built
// with PROBES include this file. Mirrors `passes::probes::ProbeTable`.
#flags ENVIRONMENT PROBE_LOOP PROBES_COVER
#include "common/ibl.wgsl"

struct Probe {
    // xyz centre (world), w 0 box, 1 sphere
    center_kind: vec4<f32>,
    // xyz proxy half extent (box) or x radius (sphere), w 1 parallax-corrected, 0 not
    proxy: vec4<f32>,
    // xyz influence half extent or x radius, w blend distance
    influence: vec4<f32>,
}

struct ProbeTable {
    probes: array<Probe, 8>,
    // x probe count, y the cubes' last mip, z compensation (1 on, 0 off)
    params: vec4<f32>,
}

@group(0) @binding(20) var<uniform> probe_table: ProbeTable;
@group(0) @binding(21) var probe_cubes: texture_cube_array<f32>;

// `ReflectionProbe::weight`.
fn probe_weight(pr: Probe, p: vec3<f32>) -> f32 {
    let d = p - pr.center_kind.xyz;
    var inside: f32;
    if pr.center_kind.w > 0.5 {
        inside = pr.influence.x - length(d);
    } else {
        let q = pr.influence.xyz - abs(d);
        inside = min(q.x, min(q.y, q.z));
    }
    if inside <= 0.0 {
        return 0.0;
    }
    return clamp(inside / max(pr.influence.w, 1e-6), 0.0, 1.0);
}

// `ReflectionProbe::lookup_direction`.
fn probe_direction(pr: Probe, p: vec3<f32>, r: vec3<f32>) -> vec3<f32> {
    if pr.proxy.w < 0.5 {
        return r;
    }
    let d = p - pr.center_kind.xyz;
    var t: f32;
    if pr.center_kind.w > 0.5 {
        let b = dot(d, r);
        let c = dot(d, d) - pr.proxy.x * pr.proxy.x;
        if c > 0.0 {
            return r;
        }
        t = -b + sqrt(max(b * b - c, 0.0));
    } else {
        let h = pr.proxy.xyz;
        if any(abs(d) > h) {
            return r;
        }
        let inv = 1.0 / r;
        let far = max((h - d) * inv, (-h - d) * inv);
        t = min(far.x, min(far.y, far.z));
    }
    let hit = d + r * t;
    return select(r, normalize(hit), dot(hit, hit) > 1e-12);
}

struct ProbeLight {
    diffuse: vec3<f32>,
    specular: vec3<f32>,
}

// The image-based light at world position `p` (`s` the surface), `occlusion` applied:
// the diffuse part (irradiance on what the specular lobe leaves) and the specular.
// Specular: each probe's prefiltered capture, parallax-corrected, by weight; the
// environment (or nothing) for the weight left. Diffuse: with an environment, its
// irradiance times the sky visibility the probes saw around the normal (alpha of
// their last mip; 1 for the weight left), so a closed room gets no sky; without one,
// the uniform ambient stand-in as frames without probes take it. Light bounced off the
// captured surfaces is not added as diffuse (the reference renders no such bounce
// unless asked for `gi`).
fn probe_light(s: Surface, p: vec3<f32>, occlusion: f32) -> ProbeLight {
    let compensation = probe_table.params.z;
    let albedo = ibl_specular_albedo(s, compensation);
    let roughness = sqrt(s.alpha);
    let last = probe_table.params.y;
    let r = reflect(-s.v, s.n);
    var specular = vec3<f32>(0.0);
    var sky = 0.0;
    var left = 1.0;
#if PROBE_LOOP
    let count = u32(probe_table.params.x);
#else
    // One probe: a constant count, so the loop unrolls (lavapipe's loop over a uniform
    // count of one cost as much as two copies of its body).
    let count = 1u;
#endif
    for (var i = 0u; i < count; i += 1u) {
        let pr = probe_table.probes[i];
        let w = min(probe_weight(pr, p), left);
        if w > 0.0 {
            let dr = probe_direction(pr, p, r);
            let dn = probe_direction(pr, p, s.n);
            specular += w * textureSampleLevel(probe_cubes, ibl_sampler, dr, i, roughness * last).rgb;
            sky += w * textureSampleLevel(probe_cubes, ibl_sampler, dn, i, last).a;
            left -= w;
        }
    }
    var out: ProbeLight;
#if ENVIRONMENT
#if PROBES_COVER
    // A probe's full weight covers every visible instance (a closed room): no pixel
    // leaves any, and no cube read that lavapipe would run whatever the branch said.
#else
    if left > 0.0 {
        specular += left * environment_radiance(r, roughness);
    }
#endif
    let irradiance = environment_irradiance(s.n) * (sky + left);
    out.diffuse = s.diffuse_color * (vec3<f32>(1.0) - albedo) * irradiance * occlusion;
#else
    out.diffuse = s.diffuse_color * view.ambient_exposure.rgb * occlusion;
#endif
    out.specular = specular * albedo * specular_occlusion(s.n_dot_v, occlusion, roughness);
    return out;
}
