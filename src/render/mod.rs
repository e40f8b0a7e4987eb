//! The wgpu renderer. It consumes [`crate::frame::FrameData`] and never touches the ECS.

pub mod gbuffer;
