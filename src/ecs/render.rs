//! The render system: draws the [`ExtractedFrame`] into a [`RenderOutput`].

use super::components::ExtractedFrame;
use crate::render::surface::{Presented, SurfaceOutput};
use crate::render::{FrameStats, HeadlessRenderer, RenderError};
use bevy_ecs::prelude::*;

/// Where frames go. Insert one to have the schedule render; without it the
/// [`ExtractedFrame`] is left for your own renderer.
#[derive(Resource, Debug)]
pub enum RenderOutput {
    Headless(Box<HeadlessRenderer>),
    Window(Box<SurfaceOutput>),
}

/// Statistics of the last rendered frame, or why nothing was drawn.
#[derive(Resource, Debug, Default)]
pub struct LastFrameStats {
    pub stats: Option<FrameStats>,
    pub skipped: Option<&'static str>,
    /// Why the last frame failed, when it did.
    pub error: Option<RenderError>,
}

pub fn render_frame(
    output: Option<ResMut<RenderOutput>>,
    frame: Res<ExtractedFrame>,
    mut last: ResMut<LastFrameStats>,
) {
    let Some(mut output) = output else { return };
    let Some(frame) = frame.0.as_ref() else {
        last.skipped = Some("no camera");
        return;
    };
    match output.as_mut() {
        RenderOutput::Headless(r) => match r.render(frame) {
            Ok(stats) => {
                last.stats = Some(stats);
                last.skipped = None;
                last.error = None;
            }
            Err(e) => last.error = Some(e),
        },
        RenderOutput::Window(s) => match s.present(frame) {
            Presented::Shown(stats) => {
                last.stats = Some(stats);
                last.skipped = None;
                last.error = None;
            }
            Presented::Skipped(why) => last.skipped = Some(why),
            Presented::Failed(e) => last.error = Some(e),
        },
    }
}
