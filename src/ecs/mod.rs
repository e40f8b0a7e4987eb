//! The bevy_ecs integration: components, systems and the plugin. The only module that imports bevy_ecs.
//!
//! Entities carry authored components ([`Transform`], [`MeshHandle`] + [`MaterialHandle`],
//! [`PointLight`] / [`SpotLight`] / [`DirectionalLight`], one [`Camera`]). Each schedule run,
//! the systems of [`LamplightSet`] turn them into an [`ExtractedFrame`] holding the plain
//! [`FrameData`](crate::frame::FrameData) the renderer consumes. Every system uses change
//! detection, so an entity that does not change costs nothing after its first frame.
//! See [`LamplightPlugin`] for setup.

#[cfg(feature = "bevy_app")]
mod app;
mod bounds;
mod components;
mod extract;
mod light_lists;
mod plugin;
mod render;
mod scene_app;
mod visibility;

use bevy_ecs::schedule::SystemSet;

#[cfg(feature = "bevy_app")]
pub use app::{
    ArgsError, FrameTime, HeadlessRun, Input, KeyCode, LamplightPluginIn, LamplightWindowPlugin,
    MouseButton, RunMode, run_headless, run_window,
};
pub use bounds::{light_volume, update_light_volumes, update_world_bounds};
pub use components::{
    AssetStore, BakedLight, Camera, CameraExposure, CameraShadows, CastsShadows, DirectionalLight,
    EcsStats, ExtractedFrame, ExtractedViews, ImageView, LightVolume, Lightmapped,
    LoadedEnvironment, LoadedLightmaps, MaterialHandle, MeshHandle, PointLight, ReflectionProbe,
    RenderSize, SpotLight, StaticCaster, Transform, Visibility, WorldBounds,
};
pub use extract::{
    SlotTable, build_frame, build_views, extract_instances, extract_lights, release_previous_frame,
};
pub use light_lists::{LightListState, update_light_lists};
pub use plugin::{LamplightPlugin, spawn_scene};
pub use render::{
    FrameRendered, LastFrameStats, RenderOutput, ViewImage, ViewImages, render_frame,
};
pub use scene_app::{MovingCamera, MovingInstance, MovingLight, SceneApp, apply_lightmaps};
pub use visibility::{
    CameraFeatures, InstanceFilter, VisibleEntities, update_visibility, view_data, view_data_with,
};

/// The phases of a lamplight frame, configured to run in this order.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LamplightSet {
    /// Recompute [`WorldBounds`] and [`LightVolume`] of changed entities.
    Bounds,
    /// Frustum-cull instances into [`VisibleEntities`] when something relevant changed.
    Visibility,
    /// Update the instance and light [`SlotTable`]s and build the [`ExtractedFrame`].
    Extract,
    /// Inside [`Extract`](Self::Extract), after the tables are updated and before the frame
    /// is built: bring the per-object light lists ([`LightListState`]) up to date. The lists
    /// are indexed by table slot, and slots are only known once the tables are updated
    /// (despawns swap-remove, spawns append), hence here rather than before `Extract`.
    LightLists,
    /// Draw the [`ExtractedFrame`] into the [`RenderOutput`], if there is one.
    Render,
}

/// Everything a lamplight user needs: `use lamplight::ecs::prelude::*;`.
pub mod prelude {
    pub use super::{
        AssetStore, BakedLight, Camera, CameraExposure, CameraShadows, CastsShadows,
        DirectionalLight, EcsStats, ExtractedFrame, ExtractedViews, FrameRendered, ImageView,
        LamplightPlugin, LamplightSet, LastFrameStats, LightVolume, Lightmapped, LoadedEnvironment,
        LoadedLightmaps, MaterialHandle, MeshHandle, PointLight, ReflectionProbe, RenderOutput,
        RenderSize, SceneApp, SpotLight, Transform, Visibility, VisibleEntities, WorldBounds,
        spawn_scene,
    };
    #[cfg(feature = "bevy_app")]
    pub use super::{FrameTime, Input, KeyCode, LamplightWindowPlugin, MouseButton, RunMode};
}
