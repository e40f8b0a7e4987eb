// The cluster grid: 32×32-pixel tiles × exponential depth slices from the near plane
// to the farthest visible geometry.
const CLUSTER_TILE: u32 = 32u;
const CLUSTER_SLICES: u32 = 16u;
const CLUSTER_CAPACITY: u32 = 128u;

fn cluster_dims(view: View) -> vec3<u32> {
    let size = vec2<u32>(view.size.xy);
    return vec3<u32>((size + vec2<u32>(CLUSTER_TILE - 1u)) / CLUSTER_TILE, CLUSTER_SLICES);
}

fn cluster_index(dims: vec3<u32>, c: vec3<u32>) -> u32 {
    return (c.z * dims.y + c.y) * dims.x + c.x;
}

fn slice_scale(view: View) -> f32 {
    return f32(CLUSTER_SLICES) / log2(max(view.depth_bounds.x / view.camera_position.w, 1.0001));
}

// Slice of a view distance (>= near).
fn slice_of(view: View, dist: f32) -> u32 {
    let s = log2(max(dist / view.camera_position.w, 1.0)) * slice_scale(view);
    return min(u32(max(s, 0.0)), CLUSTER_SLICES - 1u);
}

// View distance at the near side of slice k (k = CLUSTER_SLICES gives the far bound).
fn slice_start(view: View, k: u32) -> f32 {
    return view.camera_position.w * exp2(f32(k) / slice_scale(view));
}
