// Perceptual luma of a display-image texel, the edge measure of the anti-aliasing
// passes. `DISPLAY_LINEAR` (a pipeline constant) says the texture is sRGB-encoded in
// storage, so sampling it returns linear values that are brought back to display space.
override DISPLAY_LINEAR: bool = true;

fn display_luma(c: vec3<f32>) -> f32 {
    var v = c;
    if DISPLAY_LINEAR {
        // A square root is within 0.04 of the sRGB curve: enough to compare contrasts.
        v = sqrt(max(c, vec3<f32>(0.0)));
    }
    return dot(v, vec3<f32>(0.299, 0.587, 0.114));
}
