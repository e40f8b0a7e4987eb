// The occlusion test's depth pyramid (`gbuffer/occlusion.wgsl`): each texel holds the
// farthest (reverse-Z: smallest) depth of the texels below it. Level 0 is a quarter of
// the depth's resolution; a coarser level's texel x covers the finer level's 2x and
// 2x + 1, and its last texel also the finer level's odd last one, so a pixel p lies
// under texel min(p >> (l + 2), width - 1) of level l.

@group(0) @binding(0) var depth: texture_depth_2d;
@group(0) @binding(1) var finer: texture_2d<f32>;
@group(0) @binding(2) var coarser: texture_storage_2d<r32float, write>;
@group(0) @binding(3) var point: sampler;

// The finer texels `(lo, hi)` under coarser texel `t`, of a finer level `finer_dims`.
fn footprint(t: vec2<u32>, finer_dims: vec2<u32>, coarser_dims: vec2<u32>) -> array<vec2<u32>, 2> {
    let lo = 2u * t;
    let hi = select(2u * t + 1u, finer_dims - 1u, t == coarser_dims - 1u);
    return array<vec2<u32>, 2>(min(lo, finer_dims - 1u), min(hi, finer_dims - 1u));
}

// The shared corner of finer texels 2t .. 2t + 1, where a gather fetches those four
// (one fetch for four loads: lavapipe pays per fetch).
fn corner(t: vec2<u32>, finer_dims: vec2<u32>) -> vec2<f32> {
    return vec2<f32>(2u * t + 1u) / vec2<f32>(finer_dims);
}

fn min4(v: vec4<f32>) -> f32 {
    return min(min(v.x, v.y), min(v.z, v.w));
}

// Level 0 (quarter resolution: texel t covers depth pixels 4t .. 4t + 3, the last one
// to the edge) from the G-buffer depth, by four gathers.
@compute @workgroup_size(8, 8)
fn cs_depth(@builtin(global_invocation_id) id: vec3<u32>) {
    let out_dims = textureDimensions(coarser);
    if any(id.xy >= out_dims) {
        return;
    }
    let dims = textureDimensions(depth);
    let t = id.xy;
    let size = vec2<f32>(dims);
    var m = 3.0e38;
    for (var k = 0u; k < 4u; k++) {
        let c = vec2<f32>(4u * t + vec2<u32>(1u + 2u * (k & 1u), 1u + (k & 2u)));
        m = min(m, min4(textureGather(depth, point, c / size)));
    }
    // The last column or row: the depth pixels beyond 4t + 3.
    let lo = min(4u * t, dims - 1u);
    let hi = select(4u * t + 3u, dims - 1u, t == out_dims - 1u);
    if any(hi > 4u * t + 3u) {
        for (var y = lo.y; y <= hi.y; y++) {
            for (var x = lo.x; x <= hi.x; x++) {
                m = min(m, textureLoad(depth, vec2<u32>(x, y), 0));
            }
        }
    }
    textureStore(coarser, id.xy, vec4<f32>(m, 0.0, 0.0, 0.0));
}

// Level l from level l - 1.
@compute @workgroup_size(8, 8)
fn cs_reduce(@builtin(global_invocation_id) id: vec3<u32>) {
    let out_dims = textureDimensions(coarser);
    if any(id.xy >= out_dims) {
        return;
    }
    let dims = textureDimensions(finer, 0);
    let r = footprint(id.xy, dims, out_dims);
    var m = min4(textureGather(0, finer, point, corner(id.xy, dims)));
    if any(r[1] > 2u * id.xy + 1u) {
        for (var y = r[0].y; y <= r[1].y; y++) {
            for (var x = r[0].x; x <= r[1].x; x++) {
                m = min(m, textureLoad(finer, vec2<u32>(x, y), 0).r);
            }
        }
    }
    textureStore(coarser, id.xy, vec4<f32>(m, 0.0, 0.0, 0.0));
}
