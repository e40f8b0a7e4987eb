// The cluster grid: 16×16-pixel tiles × exponential depth slices from the nearest to
// the farthest visible geometry (view.depth_bounds.y .. x).
const CLUSTER_TILE: u32 = 16u;
const CLUSTER_SLICES: u32 = 16u;
const CLUSTER_CAPACITY: u32 = 256u;

fn cluster_dims(view: View) -> vec3<u32> {
    let size = vec2<u32>(view.size.xy);
    return vec3<u32>((size + vec2<u32>(CLUSTER_TILE - 1u)) / CLUSTER_TILE, CLUSTER_SLICES);
}

fn cluster_index(dims: vec3<u32>, c: vec3<u32>) -> u32 {
    return (c.z * dims.y + c.y) * dims.x + c.x;
}

fn slice_scale(view: View) -> f32 {
    return f32(CLUSTER_SLICES) / log2(max(view.depth_bounds.x / view.depth_bounds.y, 1.0001));
}

// Slice of a view distance; everything nearer than the first slice belongs to it.
fn slice_of(view: View, dist: f32) -> u32 {
    let s = log2(max(dist / view.depth_bounds.y, 1.0)) * slice_scale(view);
    return min(u32(max(s, 0.0)), CLUSTER_SLICES - 1u);
}

// View distance at the near side of slice k (k = CLUSTER_SLICES gives the far bound);
// slice 0 reaches back to the near plane.
fn slice_start(view: View, k: u32) -> f32 {
    if k == 0u {
        return view.camera_position.w;
    }
    return view.depth_bounds.y * exp2(f32(k) / slice_scale(view));
}
