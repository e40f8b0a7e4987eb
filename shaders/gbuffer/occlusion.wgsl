// Two-phase occlusion culling of the G-buffer's instances (`render::geometry`).
//
// One argument entry per instance slot. `cs_prepare` turns on, in the early argument
// buffer, the instances visible last frame; the G-buffer draws them; `cs_depth` and
// `cs_reduce` build a max-reduced (reverse-Z: minimum) depth pyramid of what they drew,
// its level 0 at a quarter of the resolution; `cs_cull` tests every instance's world box against it
// and turns on, in the late argument buffer, those not hidden that the early draws
// missed. A box is hidden when its nearest corner lies behind the farthest depth over
// every pixel it may cover, so nothing visible in the finished frame is ever culled.

struct Params {
    clip_from_world: mat4x4<f32>,
    size: vec2<u32>,
    count: u32,
    levels: u32,
}

struct Entry {
    box_min: vec3<f32>,
    instance: u32,
    box_max: vec3<f32>,
    // Level of detail, for the counts.
    level: u32,
}

// `DrawIndexedIndirectArgs`.
struct Args {
    index_count: u32,
    instance_count: u32,
    first_index: u32,
    base_vertex: i32,
    first_instance: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> entries: array<Entry>;
@group(0) @binding(2) var<storage, read_write> visible: array<u32>;
@group(0) @binding(3) var<storage, read_write> early: array<Args>;
@group(0) @binding(4) var<storage, read_write> late: array<Args>;
// Drawn early, drawn late, culled (drawn in neither), tested; then triangles and
// instances drawn per level (`geometry::COUNTED_LEVELS`); last, those found hidden
// (culled, or drawn early but hidden now).
const LEVELS: u32 = 4u;
@group(0) @binding(5) var<storage, read_write> counts: array<atomic<u32>, 13>;
@group(0) @binding(6) var pyramid: texture_2d<f32>;

// Relative depth margin of the test (reverse-Z values compared in f32).
const DEPTH_MARGIN: f32 = 1e-4;

@compute @workgroup_size(64)
fn cs_prepare(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x;
    if k >= params.count {
        return;
    }
    let v = min(visible[entries[k].instance], 1u);
    early[k].instance_count = v;
    atomicAdd(&counts[0], v);
    count_drawn(entries[k].level, early[k].index_count, v);
}

fn count_drawn(level: u32, index_count: u32, drawn: u32) {
    if drawn != 0u {
        atomicAdd(&counts[4u + level], index_count / 3u);
        atomicAdd(&counts[4u + LEVELS + level], 1u);
    }
}

fn hidden(e: Entry) -> bool {
    let size = vec2<f32>(params.size);
    var lo = vec2<f32>(3.0e38);
    var hi = vec2<f32>(-3.0e38);
    var nearest = -3.0e38;
    for (var c = 0u; c < 8u; c++) {
        let p = select(e.box_min, e.box_max, vec3<bool>((c & 1u) != 0u, (c & 2u) != 0u, (c & 4u) != 0u));
        let clip = params.clip_from_world * vec4<f32>(p, 1.0);
        // A corner at or behind the eye: its projection is unbounded.
        if !(clip.w > 1e-4) {
            return false;
        }
        let ndc = clip.xyz / clip.w;
        let px = vec2<f32>((ndc.x * 0.5 + 0.5) * size.x, (0.5 - ndc.y * 0.5) * size.y);
        lo = min(lo, px);
        hi = max(hi, px);
        nearest = max(nearest, ndc.z);
    }
    if hi.x < 0.0 || hi.y < 0.0 || lo.x > size.x || lo.y > size.y {
        return false;
    }
    // Every pixel whose centre the projection may cover, one more each side.
    let last = vec2<i32>(params.size) - 1;
    let p0 = vec2<u32>(clamp(vec2<i32>(floor(lo - 1.0)), vec2<i32>(0), last));
    let p1 = vec2<u32>(clamp(vec2<i32>(floor(hi + 1.0)), vec2<i32>(0), last));
    let span = max(p1.x - p0.x, p1.y - p0.y) + 1u;
    // The pyramid level (texels of 2^l pixels; level 0 is l = 2) where the rectangle
    // spans at most three texels a side, plus one for the alignment.
    var l = 2u;
    while l < params.levels + 1u && (span >> l) > 2u {
        l++;
    }
    let level = i32(l - 2u);
    // The level's size from level 0's: `textureDimensions` of a level that differs
    // between invocations is the first invocation's on llvmpipe.
    let dims = max(textureDimensions(pyramid, 0) >> vec2<u32>(l - 2u), vec2<u32>(1u));
    let t0 = min(p0 >> vec2<u32>(l), dims - 1u);
    let t1 = min(p1 >> vec2<u32>(l), dims - 1u);
    var farthest = 3.0e38;
    for (var y = t0.y; y <= t1.y; y++) {
        for (var x = t0.x; x <= t1.x; x++) {
            farthest = min(farthest, textureLoad(pyramid, vec2<u32>(x, y), level).r);
        }
    }
    return nearest * (1.0 + DEPTH_MARGIN) < farthest;
}

@compute @workgroup_size(64)
fn cs_cull(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x;
    if k >= params.count {
        return;
    }
    let e = entries[k];
    let was = min(visible[e.instance], 1u);
    let now = select(1u, 0u, hidden(e));
    let draw = now * (1u - was);
    late[k].instance_count = draw;
    visible[e.instance] = now;
    atomicAdd(&counts[1], draw);
    atomicAdd(&counts[2], (1u - was) * (1u - now));
    atomicAdd(&counts[3], 1u);
    atomicAdd(&counts[12], 1u - now);
    count_drawn(e.level, late[k].index_count, draw);
}
