// The material table indexed by the G-buffer's material ID. Mirrors `render::gpu_types::GpuMaterial`.
// Entries the deferred passes' uniform copy of the table holds: every ID the G-buffer
// can store (`MATERIAL_BITS`).
const MATERIAL_CAPACITY: u32 = 1024u;

struct Material {
    base_color: vec4<f32>,
    // rgb emitted radiance, a perceptual roughness
    emissive_roughness: vec4<f32>,
    // x metallic, y 1 when its draws sample maps (MAPS), z 1 when unlit
    params: vec4<f32>,
}

// One texture slot of `MaterialMaps`: uv' = (dot(row0.xyz, uv1), dot(row1.xyz, uv1)) for
// uv1 = (uv, 1) (`KHR_texture_transform`); row0.w the UV set (0 or 1), row1.w 1 when a
// texture is bound.
struct TextureSlot {
    row0: vec4<f32>,
    row1: vec4<f32>,
}

// Per material, group 2 of the instance pipelines under MAPS. Mirrors
// `render::gpu_types::GpuMaterialMaps`; semantics are `scene::material`'s.
struct MaterialMaps {
    // base colour, metallic-roughness, normal, occlusion, emissive
    slots: array<TextureSlot, 5>,
    base_color: vec4<f32>,
    // metallic, roughness, normal scale, occlusion strength
    factors: vec4<f32>,
    // rgb emitted radiance multiplying the emissive texture, a the alpha cutoff (-1: none)
    emissive_cutoff: vec4<f32>,
}
