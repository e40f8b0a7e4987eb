// The material table indexed by the G-buffer's material ID. Mirrors `render::gpu_types::GpuMaterial`.
struct Material {
    base_color: vec4<f32>,
    // rgb emitted radiance, a perceptual roughness
    emissive_roughness: vec4<f32>,
    // x metallic, y 1 when a base colour texture is bound
    params: vec4<f32>,
}
