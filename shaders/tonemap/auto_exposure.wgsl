// Auto exposure: the geometric mean luminance of the HDR image, the EV100 that maps it
// to the key value, adapted from the last frame's. Mirrors `frame::AutoExposure`.
// One workgroup strides over every pixel (coalesced rows), then reduces in shared
// memory; thread 0 writes the state the renderer copies into the view uniform.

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

const THREADS: u32 = 256u;
var<workgroup> log_sums: array<f32, 256>;
var<workgroup> counts: array<u32, 256>;

@compute @workgroup_size(256)
fn cs(@builtin(local_invocation_index) li: u32) {
    let size = textureDimensions(hdr_texture);
    let n = size.x * size.y;
    var sum = 0.0;
    var count = 0u;
    for (var i = li; i < n; i += THREADS) {
        let p = vec2<u32>(i % size.x, i / size.x);
        let c = textureLoad(hdr_texture, p, 0).rgb;
        let y = dot(c, vec3<f32>(0.2126, 0.7152, 0.0722));
        if y > params.min_luminance && textureLoad(depth_texture, p, 0) > 0.0 {
            sum += log2(y);
            count += 1u;
        }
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
        if counts[0] > 0u {
            average = exp2(log_sums[0] / f32(counts[0]));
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
