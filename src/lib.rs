//! lamplight: a deferred renderer plugin for `bevy_ecs` with a material-ID G-buffer.
//!
//! Data flows one way: ECS components → systems (bounds, visibility, light lists, extract) →
//! [`frame::FrameData`] → [`render::Renderer`]. Only [`ecs`] imports `bevy_ecs`.

pub mod bake;
pub mod bench;
pub mod demo;
pub mod ecs;
pub mod environment;
pub mod frame;
pub mod fuzz;
pub mod hdr;
pub mod io;
pub mod ktx2;
pub mod lights;
pub mod math;
pub mod metrics;
pub mod probes;
pub mod reference;
pub mod render;
pub mod scene;
pub mod shading;
pub mod soak;
pub mod trace;
