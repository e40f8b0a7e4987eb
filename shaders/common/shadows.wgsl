// Shadow-map visibility (flag SHADOWS), multiplied into every light in `add_light`.
// Mirrors `render::gpu_types::GpuShadowMap`. The includer declares `view`.
#flags POINT_LIGHTS_ONLY SHADOW_UBO SHADOW_WINDOWS
//
// Bias without hand tuning: the receiver moves along its normal by a fraction of the
// world size of a shadow texel there, and each tap's reference depth follows the
// receiver's plane in the map (the depth gradient over the map, from two points on the
// tangent plane), plus a slope-scaled allowance of one texel of that gradient for the
// map's quantisation. Reverse-Z maps: larger depth is nearer the light.

struct ShadowMap {
    // camera-relative position (w = 1) to the map's reverse-Z clip space
    clip_from_camera: mat4x4<f32>,
    // xy: the map's block origin in its atlas page (uv), z: page (array layer),
    // w: resolution in texels (0: the map holds no caster, everything is lit)
    viewport: vec4<f32>,
    // x: the map's side as a share of the page (resolution / page size), yz: the block
    // origin in texels
    extent: vec4<f32>,
    // x: 1 orthographic, 0 perspective; y: near plane (perspective); z: world size of a
    // texel (orthographic) or of a texel per unit of distance (perspective); w: emitter radius
    params: vec4<f32>,
    // x: perspective, the least depth of any caster (no blocker is nearer the light);
    // w: for a cascade, the view depth up to which it is used
    split: vec4<f32>,
}

const SHADOW_NONE: u32 = 0u;
const SHADOW_HARD: u32 = 1u;
const SHADOW_PCF: u32 = 2u;
const SHADOW_PCSS: u32 = 3u;
// Normal offset, in texels of the receiver's world texel size.
const SHADOW_NORMAL_OFFSET: f32 = 0.75;
// Slope-scaled allowance, in texels of the receiver plane's depth gradient.
const SHADOW_SLOPE_BIAS: f32 = 1.5;
// The largest blocker search and penumbra radius, as a share of the map.
const SHADOW_MAX_SEARCH_UV: f32 = 0.06;
const SHADOW_BLOCKER_TAPS: u32 = 6u;
const GOLDEN_ANGLE: f32 = 2.39996323;

@group(0) @binding(1) var shadow_atlas: texture_depth_2d_array;
@group(0) @binding(2) var shadow_cmp: sampler_comparison;
@group(0) @binding(4) var<storage, read> shadow_maps: array<ShadowMap>;

#include "common/light_shadows.wgsl"

#if SHADOW_UBO
// The same tables in uniform windows of 4096 rows (`passes::SHADOW_TABLE_WINDOWS`,
// `ShadowPlan::uniform_table`): light i's entry in rows 2i, 2i + 1 of window 0; map k
// in the 7 rows of slot view.flags.y + k, 585 slots a window (none across two); the
// maps of SHADOW_WINDOWS frames go on into windows 1 and 2. SIMD drivers gather
// uniform elements several times faster than they load storage ones.
const SHADOW_WINDOW_ROWS: u32 = 4096u;
const SHADOW_WINDOW_SLOTS: u32 = 585u;
struct ShadowWindow {
    rows: array<vec4<u32>, SHADOW_WINDOW_ROWS>,
}
@group(0) @binding(6) var<uniform> shadow_window_0: ShadowWindow;
#if SHADOW_WINDOWS
@group(0) @binding(7) var<uniform> shadow_window_1: ShadowWindow;
@group(0) @binding(8) var<uniform> shadow_window_2: ShadowWindow;
#endif

// A map from its 7 rows: the matrix's columns, viewport, extent (w: the least caster
// depth, `split.x`), params.
fn shadow_map_of_rows(c0: vec4<u32>, c1: vec4<u32>, c2: vec4<u32>, c3: vec4<u32>, viewport: vec4<u32>, extent: vec4<u32>, params: vec4<u32>) -> ShadowMap {
    let clip = mat4x4<f32>(bitcast<vec4<f32>>(c0), bitcast<vec4<f32>>(c1), bitcast<vec4<f32>>(c2), bitcast<vec4<f32>>(c3));
    let e = bitcast<vec4<f32>>(extent);
    return ShadowMap(clip, bitcast<vec4<f32>>(viewport), e, bitcast<vec4<f32>>(params), vec4<f32>(e.w, 0.0, 0.0, 0.0));
}

fn light_shadow(i: u32) -> LightShadow {
    return LightShadow(shadow_window_0.rows[2u * i], bitcast<vec4<f32>>(shadow_window_0.rows[2u * i + 1u]));
}

// Map `index`. Under SHADOW_WINDOWS every window's rows are loaded and the pixel keeps
// its own (WGSL cannot index bindings; a branch would run every side's loads anyway).
fn shadow_map(index: u32) -> ShadowMap {
    let s = view.flags.y + index;
    let k = (s % SHADOW_WINDOW_SLOTS) * 7u;
    var m = shadow_map_of_rows(shadow_window_0.rows[k], shadow_window_0.rows[k + 1u], shadow_window_0.rows[k + 2u], shadow_window_0.rows[k + 3u], shadow_window_0.rows[k + 4u], shadow_window_0.rows[k + 5u], shadow_window_0.rows[k + 6u]);
#if SHADOW_WINDOWS
    let w = s / SHADOW_WINDOW_SLOTS;
    let m1 = shadow_map_of_rows(shadow_window_1.rows[k], shadow_window_1.rows[k + 1u], shadow_window_1.rows[k + 2u], shadow_window_1.rows[k + 3u], shadow_window_1.rows[k + 4u], shadow_window_1.rows[k + 5u], shadow_window_1.rows[k + 6u]);
    let m2 = shadow_map_of_rows(shadow_window_2.rows[k], shadow_window_2.rows[k + 1u], shadow_window_2.rows[k + 2u], shadow_window_2.rows[k + 3u], shadow_window_2.rows[k + 4u], shadow_window_2.rows[k + 5u], shadow_window_2.rows[k + 6u]);
    if w == 1u {
        m = m1;
    }
    if w == 2u {
        m = m2;
    }
#endif
    return m;
}
#else
fn light_shadow(i: u32) -> LightShadow {
    return light_shadows[i];
}

fn shadow_map(index: u32) -> ShadowMap {
    return shadow_maps[index];
}
#endif

// Which of the light's maps covers `p` (camera-relative), -1 for none. Straight-line
// code: lavapipe runs both sides of every branch and a loop's first iteration whatever
// the condition, so a cascade loop would cost every shadowed light's every pixel.
fn shadow_map_index(ls: LightShadow, ty: u32, light_pos: vec3<f32>, p: vec3<f32>) -> i32 {
#if POINT_LIGHTS_ONLY
#else
    // Cascades: the first whose split reaches the point's view depth.
    let depth = -to_view_space(view, p).z;
    let used = vec4<u32>(0u, 1u, 2u, 3u) < vec4<u32>(ls.map.y);
    let past = select(vec4<u32>(0u), vec4<u32>(1u), (vec4<f32>(depth) > ls.splits) & used);
    let k = past.x + past.y + past.z + past.w;
    let cascade = select(-1, i32(ls.map.x + k), k < ls.map.y);
#endif
    // Cube faces +X, -X, +Y, -Y, +Z, -Z.
    let d = p - light_pos;
    let a = abs(d);
    let x_major = a.x >= a.y && a.x >= a.z;
    let y_major = a.y >= a.z;
    let face = select(
        select(select(5u, 4u, d.z > 0.0), select(3u, 2u, d.y > 0.0), y_major),
        select(1u, 0u, d.x > 0.0),
        x_major,
    );
    let local = select(i32(ls.map.x), i32(ls.map.x + face), ls.map.y >= 6u);
#if POINT_LIGHTS_ONLY
    // No cascades to pick (and no view-space depth to compute for them).
    return local;
#else
    return select(local, cascade, ty == LIGHT_DIRECTIONAL);
#endif
}

// Interleaved gradient noise: a per-pixel rotation of the tap disk.
fn shadow_noise(frag: vec2<f32>) -> f32 {
    return fract(52.9829189 * fract(dot(floor(frag), vec2<f32>(0.06711056, 0.00583715))));
}

// Vogel disk taps (evenly spread, Poisson-like) without trigonometry per tap: tap `k`
// of `n` is sqrt((k + 0.5) / n) * dir, where dir starts at the per-pixel rotation and
// turns by the golden angle from one tap to the next (`next_disk_dir`).
fn disk_radius(k: u32, n: u32) -> f32 {
    return sqrt((f32(k) + 0.5) / f32(n));
}

fn next_disk_dir(dir: vec2<f32>) -> vec2<f32> {
    let c = cos(GOLDEN_ANGLE);
    let s = sin(GOLDEN_ANGLE);
    return vec2<f32>(dir.x * c - dir.y * s, dir.x * s + dir.y * c);
}

// One bilinear comparison at map uv `uv` (0..1 within the map) against `ref_depth`.
// Clamped to the centres of the map's edge texels, so the filter never reads a
// neighbouring block of the atlas.
fn shadow_compare(m: ShadowMap, uv: vec2<f32>, ref_depth: f32) -> f32 {
    let res = m.viewport.w;
    let t = m.viewport.xy + clamp(uv, vec2<f32>(0.5 / res), vec2<f32>(1.0 - 0.5 / res)) * m.extent.x;
    return textureSampleCompareLevel(shadow_atlas, shadow_cmp, t, i32(m.viewport.z), ref_depth);
}

fn shadow_depth_at(m: ShadowMap, uv: vec2<f32>) -> f32 {
    let res = m.viewport.w;
    let texel = vec2<i32>(clamp(uv * res, vec2<f32>(0.0), vec2<f32>(res - 1.0)) + m.extent.yz);
    return textureLoad(shadow_atlas, texel, i32(m.viewport.z), 0);
}

// Visibility of light `i` at the shading point: 1 lit, 0 shadowed. `l` points to the light.
//
// Written for software rasterisers, which run a branch's code for every pixel of a SIMD
// group and skip only loop iterations past the first that no pixel needs: the set-up is
// straight-line (a pixel without a map to sample just gets no taps), and there is one
// blocker loop and one filter loop, whatever the filter.
fn shadow_visibility(sh: Shading, light_position: vec3<f32>, ty: u32, i: u32, l: vec3<f32>) -> f32 {
    let ls = light_shadow(i);
    let index = shadow_map_index(ls, ty, light_position, sh.p);
    let m = shadow_map(u32(max(index, 0)));
    let res = m.viewport.w;
    let ortho = m.params.x > 0.5;
    let n = sh.s.n;
    // World size of a texel at the receiver (perspective: at its distance from the
    // light, which bounds its depth).
    let z_dist = select(length(light_position - sh.p), 1.0, ortho);
    let texel_world = m.params.z * z_dist;
    let cos_t = clamp(dot(n, l), 0.0, 1.0);
    let sin_t = sqrt(1.0 - cos_t * cos_t);
    let p = sh.p + n * (texel_world * SHADOW_NORMAL_OFFSET * (0.25 + sin_t));
    let clip = m.clip_from_camera * vec4<f32>(p, 1.0);
    let in_front = clip.w > 0.0;
    let inv_w = 1.0 / select(1.0, clip.w, in_front);
    let ndc = clip.xyz * inv_w;
    let uv = vec2<f32>(0.5 + 0.5 * ndc.x, 0.5 - 0.5 * ndc.y);
    // Lit unless the light has a map with a caster that covers the point.
    let valid = ls.map.y != 0u && ls.map.z != SHADOW_NONE && index >= 0 && res > 0.0
        && in_front && all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0)) && ndc.z <= 1.0;
    // The receiver plane's depth gradient over the map: the projection's derivative
    // along two tangents, d ndc = (d clip.xyz - ndc d clip.w) / clip.w. Any two tangents
    // spanning the plane give the same gradient.
    let tl = cross(n, l);
    let axis = select(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), abs(n.x) > 0.5);
    let t1 = select(tl, cross(n, axis), dot(tl, tl) < 1e-8);
    let t2 = cross(n, t1);
    let e1 = m.clip_from_camera * vec4<f32>(t1, 0.0);
    let e2 = m.clip_from_camera * vec4<f32>(t2, 0.0);
    let n1 = (e1.xyz - ndc * e1.w) * inv_w;
    let n2 = (e2.xyz - ndc * e2.w) * inv_w;
    let du = mat2x2<f32>(vec2<f32>(0.5 * n1.x, -0.5 * n1.y), vec2<f32>(0.5 * n2.x, -0.5 * n2.y));
    let det = determinant(du);
    // Solve du^T grad = (d depth along t1, t2).
    let dd = vec2<f32>(n1.z, n2.z);
    var grad = vec2<f32>(dd.x * du[1].y - dd.y * du[0].y, du[0].x * dd.y - du[1].x * dd.x)
        / select(1.0, det, abs(det) > 1e-20);
    grad = select(vec2<f32>(0.0), grad, abs(det) > 1e-20 && all(abs(grad) < vec2<f32>(1e30)));
    let texel_uv = 1.0 / max(res, 1.0);
    let bias = SHADOW_SLOPE_BIAS * texel_uv * length(grad) + 1e-6 * abs(ndc.z);
    let mode = ls.map.z;
    let angle = 6.2831853 * shadow_noise(sh.frag);
    let hard = mode == SHADOW_HARD;
    let taps = select(max(ls.map.w, 1u), 1u, hard);
    var radius = select(max(1.0, 0.5 * sqrt(f32(taps))) * texel_uv, 0.0, hard);
    // PCSS: blockers can hide part of a sphere of radius R from the receiver only inside
    // the cone towards it; search where that cone crosses the nearer depths, then filter
    // over the penumbra the mean blocker depth gives.
    let radius_world = m.params.w;
    let near = m.params.y;
    let z_recv = select(near / max(ndc.z, 1e-30), 1.0, ortho);
    let uv_per_world = 1.0 / (m.params.z * res * z_recv);
    let pcss = valid && mode == SHADOW_PCSS && !ortho && radius_world > 0.0;
    let search_taps = select(0u, SHADOW_BLOCKER_TAPS, pcss);
    // Blockers lie between the nearest caster and the receiver (and, a bound on the
    // search, no nearer the light than a tenth of the receiver's depth).
    let z_min = max(max(near, m.split.x), 0.1 * z_recv);
    let search = clamp(radius_world * (z_recv - z_min) / z_min * uv_per_world, texel_uv, SHADOW_MAX_SEARCH_UV);
    var blockers = 0.0;
    var blocker_sum = 0.0;
    // The disk's rotation for this pixel; trigonometry once, not per tap.
    let start = vec2<f32>(cos(angle), sin(angle));
    var dir = start;
    // Only in frames with a PCSS light (view flag bit 3): a uniform branch, which even
    // a SIMD driver skips, where the loop alone would run its first iteration for
    // every shadowed evaluation.
    if (view.flags.x & 8u) != 0u {
        for (var k = 0u; k < search_taps; k++) {
            // Tap 0 at the receiver itself: where the light's centre is hidden (umbra) a
            // blocker is found however small it is in the search disk.
            let o = sqrt(f32(k) / f32(SHADOW_BLOCKER_TAPS)) * dir * search;
            dir = next_disk_dir(dir);
            let d = shadow_depth_at(m, uv + o);
            if d > ndc.z + dot(grad, o) + bias {
                blockers += 1.0;
                blocker_sum += near / max(d, 1e-30);
            }
        }
    }
    // No blocker in the search region: lit, no filtering.
    let filtering = valid && !(pcss && blockers == 0.0);
    let z_block = blocker_sum / max(blockers, 1.0);
    let penumbra = radius_world * max(z_recv - z_block, 0.0) / max(z_block, near) * uv_per_world;
    radius = select(radius, clamp(penumbra, radius, SHADOW_MAX_SEARCH_UV), pcss);
    // Four taps on the rim first; when they agree (fully lit or fully shadowed, most
    // pixels) the filter stops there, otherwise the disk's taps follow. One loop for
    // both: lavapipe runs a loop's first iteration and a branch's taps whatever the
    // condition, so a separate rim branch would cost every evaluation its four taps
    // and the disk loop's first one.
    let rim_on = filtering && taps > 4u;
    let first_disk = select(0u, 4u, rim_on);
    let tap_count = select(0u, first_disk + taps, filtering);
    var rim_dir = start;
    var rim = 0.0;
    var sum = 0.0;
    var decided = -1.0;
    dir = start;
    for (var k = 0u; k < tap_count; k++) {
        let on_rim = k < first_disk;
        let disk_tap = select(k - first_disk, 0u, on_rim);
        let o = select(disk_radius(disk_tap, taps) * dir * radius, rim_dir * radius, on_rim);
        let v = shadow_compare(m, uv + o, ndc.z + dot(grad, o) + bias);
        if on_rim {
            rim += v;
            rim_dir = vec2<f32>(-rim_dir.y, rim_dir.x);
            if k == 3u && (rim == 0.0 || rim == 4.0) {
                decided = 0.25 * rim;
                break;
            }
        } else {
            sum += v;
            dir = next_disk_dir(dir);
        }
    }
    let filtered = select(sum / f32(taps), decided, decided >= 0.0);
    return select(1.0, filtered, filtering);
}
