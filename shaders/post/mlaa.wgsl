// Morphological anti-aliasing (Reshetov 2009) in three full-screen passes, after the GPU
// formulation of Jimenez et al. (2011); with `SMAA`, SMAA 1x's refinements (Jimenez et
// al. 2012): local contrast adaptation in the edge detection, diagonal patterns and
// sharp-corner preservation.
//
// 1. `fs_edges`: r = an edge on the pixel's left side, g = on its top side, where the
//    luma step across it exceeds a threshold. Pixels with an edge on any of their four
//    sides are written and marked in the stencil: those are the pixels the blend changes.
// 2. `fs_weights` (on marked pixels only): for each edge a pixel owns, the run of edge pixels it belongs to (a
//    search left/right or up/down, ended by the run's end or a crossing edge), the
//    crossing edges at the two ends (which side of the edge the shape turns to), and
//    from them the silhouette MLAA reconstructs: lines from half a pixel across the
//    edge at an end with a crossing edge to the run's centre. The area between that
//    line and the edge, inside this pixel and inside its neighbour, are the two blend
//    weights: (r, g) for the top edge (this pixel takes r of the pixel above; the one
//    above takes g of this one), (b, a) for the left edge likewise.
// 3. `fs_blend` (on marked pixels): each pixel mixes in its four neighbours by the
//    weights of the edges it shares with them; `fs_copy` passes the others through.
#flags SMAA
#include "common/view.wgsl"
#include "common/fullscreen.wgsl"
#include "common/luma.wgsl"

@group(0) @binding(0) var<uniform> view: View;
// The display image (edges and blend), the edges (weights), the weights (blend).
@group(1) @binding(0) var source: texture_2d<f32>;
@group(1) @binding(1) var color: texture_2d<f32>;

const THRESHOLD: f32 = 0.1;
// SMAA keeps an edge only where its step is at least this fraction of the largest step
// around it: a weak edge beside a strong one is the strong one's shading, not an edge.
const LOCAL_CONTRAST: f32 = 0.5;
// Pixels searched along an edge in each direction.
const MAX_SEARCH: i32 = 16;
const MAX_DIAGONAL: i32 = 8;
// How much of the area is kept at a corner whose two sides both run on for two pixels
// or more (SMAA's sharp-corner preservation, its default rounding of 25 %): such a
// corner is most likely a real right angle, which MLAA would round off.
const CORNER_ROUNDING: f32 = 0.25;

fn texel(t: texture_2d<f32>, p: vec2<i32>) -> vec4<f32> {
    let size = vec2<i32>(textureDimensions(t));
    return textureLoad(t, clamp(p, vec2<i32>(0), size - 1), 0);
}

fn luma(p: vec2<i32>) -> f32 {
    return display_luma(texel(source, p).rgb);
}

@fragment
fn fs_edges(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(frag.xy);
    let l = luma(p);
    let left = luma(p + vec2<i32>(-1, 0));
    let top = luma(p + vec2<i32>(0, -1));
    let right = luma(p + vec2<i32>(1, 0));
    let bottom = luma(p + vec2<i32>(0, 1));
    let size = vec2<i32>(textureDimensions(source));
    let delta = abs(vec2<f32>(l - left, l - top));
    var edges = step(vec2<f32>(THRESHOLD), delta);
    // No edge on the image border.
    edges *= vec2<f32>(vec2<bool>(p.x > 0, p.y > 0));
    // The right and bottom sides are the neighbours' left and top edges, which the
    // blend brings into this pixel too. The plain threshold finds a superset of them
    // (SMAA's contrast adaptation only removes edges), so no changed pixel goes unmarked.
    let near = abs(vec2<f32>(l - right, l - bottom));
    let far_sides = step(vec2<f32>(THRESHOLD), near)
        * vec2<f32>(vec2<bool>(p.x + 1 < size.x, p.y + 1 < size.y));
#if SMAA
    let left2 = luma(p + vec2<i32>(-2, 0));
    let top2 = luma(p + vec2<i32>(0, -2));
    let far = abs(vec2<f32>(left - left2, top - top2));
    let largest = max(max(max(delta.x, delta.y), max(near.x, near.y)), max(far.x, far.y));
    edges *= step(vec2<f32>(LOCAL_CONTRAST * largest), delta);
#endif
    // Pixels with no edge on any side keep the cleared 0 and leave the stencil
    // unmarked: the weights and blend passes skip them.
    if edges.x + edges.y + far_sides.x + far_sides.y == 0.0 {
        discard;
    }
    return vec4<f32>(edges, 0.0, 1.0);
}

fn edge_at(p: vec2<i32>) -> vec2<f32> {
    let size = vec2<i32>(textureDimensions(source));
    if any(p < vec2<i32>(0)) || any(p >= size) {
        return vec2<f32>(0.0);
    }
    return textureLoad(source, p, 0).rg;
}

// The signed area between the reconstructed silhouette and the edge, over the pixel
// [0, 1] along the edge: the run spans [-before, after + 1], the silhouette is h_start
// at its start and h_end at its end, 0 at its centre, linear in between. Positive
// heights lie inside this pixel's row. Returns (area inside this pixel, area inside the
// neighbour across the edge).
fn run_area(before: f32, after: f32, h_start: f32, h_end: f32) -> vec2<f32> {
    let x0 = -before;
    let x1 = after + 1.0;
    let c = 0.5 * (x0 + x1);
    var area = vec2<f32>(0.0);
    // Two linear pieces over [0, 1]: left of the centre, and right of it.
    let a0 = 0.0;
    let a1 = clamp(c, 0.0, 1.0);
    if a1 > a0 {
        let h = 0.5 * (h_start * (c - a0) + h_start * (c - a1)) / (c - x0);
        let s = h * (a1 - a0);
        area += select(vec2<f32>(0.0, -s), vec2<f32>(s, 0.0), s > 0.0);
    }
    let b0 = clamp(c, 0.0, 1.0);
    let b1 = 1.0;
    if b1 > b0 {
        let h = 0.5 * (h_end * (b0 - c) + h_end * (b1 - c)) / (x1 - c);
        let s = h * (b1 - b0);
        area += select(vec2<f32>(0.0, -s), vec2<f32>(s, 0.0), s > 0.0);
    }
    return area;
}

// Height of the silhouette at a run's end from its crossing edges: half a pixel into
// this pixel's row (`inside`) or into the neighbour's (`outside`); none, or both, is 0.
fn end_height(inside: bool, outside: bool) -> f32 {
    if inside == outside {
        return 0.0;
    }
    return select(-0.5, 0.5, inside);
}

// An edge run along `along` (unit step) through pixel `p`, whose edges lie on the side
// `across` points to (the neighbour's side). `own` picks the edge channel of the run,
// `cross` the channel of edges crossing it. Returns (area inside, area across).
fn orthogonal(p: vec2<i32>, along: vec2<i32>, across: vec2<i32>, own: i32, cross: i32) -> vec2<f32> {
    // Towards the start: a crossing edge on the start side of pixel q lies in q's own
    // edge texel; on the neighbour's row, in the texel across.
    var before = 0;
    var start_in = false;
    var start_out = false;
    loop {
        let q = p - along * before;
        start_in = edge_at(q)[cross] > 0.5;
        start_out = edge_at(q + across)[cross] > 0.5;
        if start_in || start_out || before >= MAX_SEARCH || edge_at(q - along)[own] < 0.5 {
            break;
        }
        before += 1;
    }
    var after = 0;
    var end_in = false;
    var end_out = false;
    loop {
        let n = p + along * (after + 1);
        end_in = edge_at(n)[cross] > 0.5;
        end_out = edge_at(n + across)[cross] > 0.5;
        if end_in || end_out || after >= MAX_SEARCH || edge_at(n)[own] < 0.5 {
            break;
        }
        after += 1;
    }
    var h_start = end_height(start_in, start_out);
    var h_end = end_height(end_in, end_out);
#if SMAA
    // A crossing edge that runs on for two pixels away from the run is the side of a
    // real corner, not a stair step.
    let q0 = p - along * before;
    let q1 = p + along * (after + 1);
    let side_start = select(-across, across * 2, start_out);
    let side_end = select(-across, across * 2, end_out);
    if h_start != 0.0 && edge_at(q0 + side_start)[cross] > 0.5 {
        h_start *= CORNER_ROUNDING;
    }
    if h_end != 0.0 && edge_at(q1 + side_end)[cross] > 0.5 {
        h_end *= CORNER_ROUNDING;
    }
#endif
    return run_area(f32(before), f32(after), h_start, h_end);
}

#if SMAA
// How many pixels a 45-degree staircase runs on from `p` in `dir`: pixels that each
// have a left and a top edge, one step across per step along. (An edge falling to the
// right, say `x + y = const`, makes one along (1, -1).)
fn diagonal_length(p: vec2<i32>, dir: vec2<i32>) -> i32 {
    var n = 0;
    loop {
        let e = edge_at(p + dir * (n + 1));
        if n >= MAX_DIAGONAL || e.x < 0.5 || e.y < 0.5 {
            break;
        }
        n += 1;
    }
    return n;
}
#endif

@fragment
fn fs_weights(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(frag.xy);
    let e = edge_at(p);
    if e.x + e.y == 0.0 {
        return vec4<f32>(0.0);
    }
    var w = vec4<f32>(0.0);
#if SMAA
    // Diagonal staircases. MLAA sees a chain of one-pixel Z shapes and moves a quarter
    // of each step pixel across; the silhouette is the 45-degree line through the
    // steps' midpoints, which cuts an eighth off each pixel at every step corner,
    // shared between its two neighbours there.
    if e.x > 0.5 && e.y > 0.5 {
        let down_left = diagonal_length(p, vec2<i32>(-1, 1));
        let up_right = diagonal_length(p, vec2<i32>(1, -1));
        if down_left + up_right >= 2 {
            return vec4<f32>(0.0625);
        }
    }
#endif
    if e.y > 0.5 {
        w = vec4<f32>(orthogonal(p, vec2<i32>(1, 0), vec2<i32>(0, -1), 1, 0), w.zw);
    }
    if e.x > 0.5 {
        w = vec4<f32>(w.xy, orthogonal(p, vec2<i32>(0, 1), vec2<i32>(-1, 0), 0, 1));
    }
    return w;
}

// The pixels the blend leaves alone (no edge on any side), copied through.
@fragment
fn fs_copy(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return texel(color, vec2<i32>(frag.xy));
}

@fragment
fn fs_blend(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let p = vec2<i32>(frag.xy);
    let w = texel(source, p);
    // What this pixel takes from its top, bottom, left and right neighbours.
    let below = texel(source, p + vec2<i32>(0, 1));
    let beside = texel(source, p + vec2<i32>(1, 0));
    var a = vec4<f32>(w.r, below.g, w.b, beside.a);
    let size = vec2<i32>(textureDimensions(source));
    a *= vec4<f32>(vec4<bool>(p.y > 0, p.y + 1 < size.y, p.x > 0, p.x + 1 < size.x));
    let total = a.x + a.y + a.z + a.w;
    let c = texel(color, p);
    if total <= 0.0 {
        return c;
    }
    if total > 1.0 {
        a /= total;
    }
    let mixed = c.rgb * (1.0 - min(total, 1.0))
        + texel(color, p + vec2<i32>(0, -1)).rgb * a.x
        + texel(color, p + vec2<i32>(0, 1)).rgb * a.y
        + texel(color, p + vec2<i32>(-1, 0)).rgb * a.z
        + texel(color, p + vec2<i32>(1, 0)).rgb * a.w;
    return vec4<f32>(mixed, c.a);
}
