// Auto exposure: the geometric mean luminance of the HDR image, the EV100 that maps it
// to the key value, adapted from the last frame's. Mirrors `frame::AutoExposure`.
// Each invocation of the first pass sums an 8×8 block into `partials`; one workgroup
// then sums those and writes the state the renderer copies into the view uniform.

struct Params {
    key: f32,
    min_ev100: f32,
    max_ev100: f32,
    dt: f32,
    speed_up: f32,
    speed_down: f32,
    // 1: take the target as is (a view's first auto-exposed frame)
    reset: u32,
    min_luminance: f32,
}

struct State {
    ev100: f32,
    // 1 / (1.2 * 2^ev100), copied into `View::ambient_exposure.a`
    multiplier: f32,
    average_luminance: f32,
    target_ev100: f32,
}

@group(0) @binding(0) var hdr_texture: texture_2d<f32>;
@group(0) @binding(1) var<uniform> params: Params;
@group(0) @binding(2) var<storage, read_write> state: State;
// Reverse-Z: 0 where no geometry was drawn (the background does not count).
@group(0) @binding(3) var depth_texture: texture_depth_2d;

// Per 8×8 block of pixels: the sum of log2 luminance and the count of pixels metered.
@group(0) @binding(4) var<storage, read_write> partials: array<vec2<f32>>;

const THREADS: u32 = 256u;
const BLOCK: u32 = 8u;
var<workgroup> log_sums: array<f32, 256>;
var<workgroup> counts: array<f32, 256>;

// Pass 1: each invocation meters one 8×8 block on its own (no shared memory and no
// barriers, which are costly on CPU drivers) and writes its partial.
@compute @workgroup_size(8, 8)
fn cs_tiles(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = textureDimensions(hdr_texture);
    let blocks = (size + vec2<u32>(BLOCK - 1u)) / BLOCK;
    if gid.x >= blocks.x || gid.y >= blocks.y {
        return;
    }
    let origin = gid.xy * BLOCK;
    let end = min(origin + vec2<u32>(BLOCK), size);
    var sum = 0.0;
    var count = 0.0;
    for (var y = origin.y; y < end.y; y++) {
        for (var x = origin.x; x < end.x; x++) {
            let p = vec2<u32>(x, y);
            let l = dot(textureLoad(hdr_texture, p, 0).rgb, vec3<f32>(0.2126, 0.7152, 0.0722));
            if l > params.min_luminance && textureLoad(depth_texture, p, 0) > 0.0 {
                sum += log2(l);
                count += 1.0;
            }
        }
    }
    partials[gid.y * blocks.x + gid.x] = vec2<f32>(sum, count);
}

// Pass 2: one workgroup sums the tiles, then meters and adapts.
@compute @workgroup_size(256)
fn cs(@builtin(local_invocation_index) li: u32) {
    let n = arrayLength(&partials);
    var sum = 0.0;
    var count = 0.0;
    for (var i = li; i < n; i += THREADS) {
        sum += partials[i].x;
        count += partials[i].y;
    }
    log_sums[li] = sum;
    counts[li] = count;
    workgroupBarrier();
    for (var s = THREADS / 2u; s > 0u; s >>= 1u) {
        if li < s {
            log_sums[li] += log_sums[li + s];
            counts[li] += counts[li + s];
        }
        workgroupBarrier();
    }
    if li == 0u {
        var average = 0.0;
        var target_ev = params.min_ev100;
        if counts[0] > 0.0 {
            average = exp2(log_sums[0] / counts[0]);
            target_ev = clamp(log2(average / (1.2 * params.key)), params.min_ev100, params.max_ev100);
        }
        var ev = target_ev;
        if params.reset == 0u {
            let speed = select(params.speed_down, params.speed_up, target_ev > state.ev100);
            ev = state.ev100 + (target_ev - state.ev100) * (1.0 - exp(-max(params.dt, 0.0) * speed));
        }
        state = State(ev, 1.0 / (1.2 * exp2(ev)), average, target_ev);
    }
}
