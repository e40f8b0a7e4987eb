//! The wgpu renderer. It consumes [`crate::frame::FrameData`] and never touches the ECS.

pub mod context;
pub mod counters;
pub mod gbuffer;
pub mod geometry;
pub mod gpu_types;
pub mod graph;
pub mod headless;
pub mod passes;
pub mod readback;
pub mod renderer;
pub mod sanitize;
pub mod scene_gpu;
pub mod shader_lib;
pub mod shadow_atlas;
pub mod smaa_tables;
pub mod stats;
pub mod surface;
pub mod targets;
pub mod textures;
pub mod timing;

pub use context::{GpuContext, GpuError};
pub use headless::HeadlessRenderer;
pub use renderer::{RenderError, Renderer, ViewId};
pub use sanitize::{IgnoredEntity, sanitize_frame};
pub use stats::{
    ExposureStats, FrameStats, LightListStats, PassStats, ShadowAtlasStats, ShadowMapState,
    ShadowMapStats,
};
