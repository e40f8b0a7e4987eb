// FXAA in the manner of Lottes' FXAA 3.11 (quality): a pixel whose 3x3 luma contrast is
// high finds the edge's orientation from the local gradient, walks along the edge in
// both directions until the luma across it changes, and samples the image shifted
// across the edge by how far the pixel is from the edge's nearer end; thin features
// under a pixel get a sub-pixel blend from the 3x3 average. Reads the display image:
// the colour as stored, the luma through a view of the same texels that does not decode
// sRGB (the encoded values are the perceptual ones, and cheaper to read).
#include "common/view.wgsl"
#include "common/fullscreen.wgsl"
#include "common/luma.wgsl"

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var color: texture_2d<f32>;
@group(1) @binding(1) var bilinear: sampler;
@group(1) @binding(2) var luma_source: texture_2d<f32>;

// Below this contrast (relative to the brightest neighbour, or absolute in dark
// regions) a pixel is left alone.
const EDGE_THRESHOLD: f32 = 0.125;
const EDGE_THRESHOLD_MIN: f32 = 0.0312;
const SUBPIXEL: f32 = 0.75;
const STEPS: i32 = 10;

fn step_size(i: i32) -> f32 {
    // Fine steps near the pixel, coarser further out.
    return select(select(select(1.0, 1.5, i >= 1), 2.0, i >= 2), select(4.0, 8.0, i >= 9), i >= 7);
}

fn luma_at(uv: vec2<f32>) -> f32 {
    return display_luma(textureSampleLevel(luma_source, bilinear, uv, 0.0).rgb);
}

// The pixel's luma and its four neighbours' (m, n, s, e, w).
struct Cross {
    m: f32,
    n: f32,
    s: f32,
    e: f32,
    w: f32,
}

fn cross_at(uv: vec2<f32>, texel: vec2<f32>) -> Cross {
    return Cross(
        luma_at(uv),
        luma_at(uv + vec2<f32>(0.0, -1.0) * texel),
        luma_at(uv + vec2<f32>(0.0, 1.0) * texel),
        luma_at(uv + vec2<f32>(1.0, 0.0) * texel),
        luma_at(uv + vec2<f32>(-1.0, 0.0) * texel),
    );
}

// The luma range across the cross and its brightest luma.
fn contrast(c: Cross) -> vec2<f32> {
    let lo = min(c.m, min(min(c.n, c.s), min(c.e, c.w)));
    let hi = max(c.m, max(max(c.n, c.s), max(c.e, c.w)));
    return vec2<f32>(hi - lo, hi);
}

// Whether FXAA leaves the pixel as it is: too little contrast around it.
fn unchanged(k: vec2<f32>) -> bool {
    return k.x < max(EDGE_THRESHOLD_MIN, k.y * EDGE_THRESHOLD);
}

// Marks (in the stencil) the pixels `fs` changes; `fs` then runs on those alone, over a
// copy of the image. Writes nothing to its colour target.
@fragment
fn fs_mark(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let texel = view.size.zw;
    if unchanged(contrast(cross_at(frag.xy * texel, texel))) {
        discard;
    }
    return vec4<f32>(0.0);
}

@fragment
fn fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let texel = view.size.zw;
    let uv = frag.xy * texel;
    let center = textureSampleLevel(color, bilinear, uv, 0.0);
    let c = cross_at(uv, texel);
    let m = c.m;
    let n = c.n;
    let s = c.s;
    let e = c.e;
    let w = c.w;
    let k = contrast(c);
    let range = k.x;
    if unchanged(k) {
        return center;
    }
    let nw = luma_at(uv + vec2<f32>(-1.0, -1.0) * texel);
    let ne = luma_at(uv + vec2<f32>(1.0, -1.0) * texel);
    let sw = luma_at(uv + vec2<f32>(-1.0, 1.0) * texel);
    let se = luma_at(uv + vec2<f32>(1.0, 1.0) * texel);

    // Sub-pixel aliasing: how far the pixel is from its neighbourhood's average.
    let average = (2.0 * (n + s + e + w) + nw + ne + sw + se) / 12.0;
    let sub = clamp(abs(average - m) / range, 0.0, 1.0);
    let sub_blend = smoothstep(0.0, 1.0, sub) * smoothstep(0.0, 1.0, sub) * SUBPIXEL;

    // A horizontal edge has a stronger vertical gradient.
    let horizontal = abs(nw + sw - 2.0 * w) + 2.0 * abs(n + s - 2.0 * m) + abs(ne + se - 2.0 * e);
    let vertical = abs(nw + ne - 2.0 * n) + 2.0 * abs(w + e - 2.0 * m) + abs(sw + se - 2.0 * s);
    let is_horizontal = horizontal >= vertical;
    // Across the edge: towards the neighbour with the larger luma step.
    var across = select(vec2<f32>(texel.x, 0.0), vec2<f32>(0.0, texel.y), is_horizontal);
    let l_neg = select(w, n, is_horizontal);
    let l_pos = select(e, s, is_horizontal);
    let g_neg = abs(l_neg - m);
    let g_pos = abs(l_pos - m);
    let negative = g_neg >= g_pos;
    let gradient = max(g_neg, g_pos) * 0.25;
    let other = select(l_pos, l_neg, negative);
    if negative {
        across = -across;
    }
    let edge_luma = 0.5 * (m + other);
    // Walk along the edge, half a pixel across it (between this pixel and `other`).
    let along = select(vec2<f32>(0.0, texel.y), vec2<f32>(texel.x, 0.0), is_horizontal);
    let start = uv + across * 0.5;
    var p_neg = start - along;
    var p_pos = start + along;
    var d_neg = luma_at(p_neg) - edge_luma;
    var d_pos = luma_at(p_pos) - edge_luma;
    var done_neg = abs(d_neg) >= gradient;
    var done_pos = abs(d_pos) >= gradient;
    for (var i = 1; i < STEPS && !(done_neg && done_pos); i++) {
        let k = step_size(i);
        if !done_neg {
            p_neg -= along * k;
            d_neg = luma_at(p_neg) - edge_luma;
            done_neg = abs(d_neg) >= gradient;
        }
        if !done_pos {
            p_pos += along * k;
            d_pos = luma_at(p_pos) - edge_luma;
            done_pos = abs(d_pos) >= gradient;
        }
    }
    let dist_neg = select(uv.y - p_neg.y, uv.x - p_neg.x, is_horizontal);
    let dist_pos = select(p_pos.y - uv.y, p_pos.x - uv.x, is_horizontal);
    let nearer_neg = dist_neg < dist_pos;
    let dist = min(dist_neg, dist_pos);
    let span = dist_neg + dist_pos;
    // Only when the luma at the nearer end moves the way the pixel differs from the
    // edge does the edge pass over this pixel.
    let end_delta = select(d_pos, d_neg, nearer_neg);
    let right_way = (end_delta < 0.0) != (m - edge_luma < 0.0);
    let edge_blend = select(0.0, 0.5 - dist / span, right_way);
    let amount = max(edge_blend, sub_blend);
    return textureSampleLevel(color, bilinear, uv + across * amount, 0.0);
}
