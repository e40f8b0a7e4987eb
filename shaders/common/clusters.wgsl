// The cluster grid: 16×16-pixel tiles × 4 depth slices. Each tile slices its own
// depth range: exponentially between the nearest and farthest geometry the tile's
// pixels hold (`tile_bounds`, from the depth buffer), so a tile of distant floor gets
// thin slices where a global slicing would give it one deep one. (More slices per
// tile evaluate a few % fewer lights but cost more in the assignment: see
// BENCHMARKS.md.)
const CLUSTER_TILE: u32 = 16u;
const CLUSTER_SLICES: u32 = 4u;

fn cluster_dims(view: View) -> vec3<u32> {
    let size = vec2<u32>(view.size.xy);
    return vec3<u32>((size + vec2<u32>(CLUSTER_TILE - 1u)) / CLUSTER_TILE, CLUSTER_SLICES);
}

fn cluster_index(dims: vec3<u32>, c: vec3<u32>) -> u32 {
    return (c.z * dims.y + c.y) * dims.x + c.x;
}

// A tile's bounds: x nearest view distance of its geometry, y the slice scale (slices
// per octave of distance), z farthest view distance, w the distance ratio from one
// slice to the next. All zero for a tile without geometry. The shading pass's slice
// lookup reads x and y only, a two-component load.
//
// Slices are at least log2(1.01) / CLUSTER_SLICES octaves deep: the shading pass finds
// a pixel's slice with log2 and the assignment builds slice boxes with exp2, and both
// are approximations on some drivers (lavapipe's are polynomials), so the slices must
// stay much wider than their error for the boxes' margin (`cluster_margin`) to cover it.
fn tile_bounds_of(near: f32, far: f32) -> vec4<f32> {
    let scale = f32(CLUSTER_SLICES) / log2(max(far / near, 1.01));
    return vec4<f32>(near, scale, far, exp2(1.0 / scale));
}

// The factor a slice box is widened by on each side: a quarter of a slice.
fn cluster_margin(bounds: vec4<f32>) -> f32 {
    return sqrt(sqrt(bounds.w));
}

// The tile's slice of view distance `dist` (clamped to the tile's range).
fn tile_slice_of(bounds: vec4<f32>, dist: f32) -> u32 {
    let s = log2(max(dist / bounds.x, 1.0)) * bounds.y;
    return min(u32(max(s, 0.0)), CLUSTER_SLICES - 1u);
}

// View distance at the near side of the tile's slice k (k = CLUSTER_SLICES: its far
// bound), exactly the tile's bounds at both ends.
fn tile_slice_start(bounds: vec4<f32>, k: u32) -> f32 {
    if k == 0u {
        return bounds.x;
    }
    if k >= CLUSTER_SLICES {
        return bounds.z;
    }
    return bounds.x * exp2(f32(k) / bounds.y);
}
