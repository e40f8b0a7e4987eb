// The material table indexed by the G-buffer's material ID. Mirrors `render::gpu_types::GpuMaterial`.
// Entries the deferred passes' uniform copy of the table holds: every ID the G-buffer
// can store (`MATERIAL_BITS`).
const MATERIAL_CAPACITY: u32 = 1024u;

struct Material {
    base_color: vec4<f32>,
    // rgb emitted radiance, a perceptual roughness
    emissive_roughness: vec4<f32>,
    // x metallic, y 1 when a base colour texture is bound
    params: vec4<f32>,
}
