//! The bevy_ecs integration: components, systems and the plugin. The only module that imports bevy_ecs.

mod bounds;
mod components;

pub use bounds::{light_volume, update_light_volumes, update_world_bounds};
pub use components::{
    AssetStore, Camera, DirectionalLight, EcsStats, ExtractedFrame, LightVolume, MaterialHandle,
    MeshHandle, PointLight, RenderSize, SpotLight, Transform, WorldBounds,
};
