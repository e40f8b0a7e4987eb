//! lamplight: a deferred renderer plugin for `bevy_ecs` with a material-ID G-buffer.

pub mod ecs;
pub mod frame;
pub mod math;
pub mod render;
pub mod scene;
