//! The render system: draws the [`ExtractedFrame`] into a [`RenderOutput`].

use super::components::{ExtractedFrame, ExtractedViews};
use crate::render::surface::{Presented, SurfaceOutput};
use crate::render::targets::Target;
use crate::render::{FrameStats, HeadlessRenderer, RenderError};
use crate::render::{GpuError, Renderer, ViewId};
use bevy_ecs::entity::EntityHashMap;
use bevy_ecs::prelude::*;

/// Where frames go. Insert one to have the schedule render; without it the
/// [`ExtractedFrame`] is left for your own renderer.
#[derive(Resource, Debug)]
pub enum RenderOutput {
    Headless(Box<HeadlessRenderer>),
    Window(Box<SurfaceOutput>),
}

impl RenderOutput {
    /// The renderer behind the output (to add a game's own pass, for example).
    pub fn renderer_mut(&mut self) -> &mut Renderer {
        match self {
            RenderOutput::Headless(r) => &mut r.renderer,
            RenderOutput::Window(s) => &mut s.renderer,
        }
    }
}

/// Statistics of the last rendered frame, or why nothing was drawn.
#[derive(Resource, Debug, Default)]
pub struct LastFrameStats {
    pub stats: Option<FrameStats>,
    pub skipped: Option<&'static str>,
    /// Why the last frame failed, when it did.
    pub error: Option<RenderError>,
}

/// Sent after each frame the [`RenderOutput`] drew, with its stats, when the world has
/// `Messages<FrameRendered>` (the `bevy_app` plugin adds them; a bare `World` that wants
/// them calls `World::init_resource::<Messages<FrameRendered>>` and updates them itself).
/// [`LastFrameStats`] holds the same stats as a resource.
#[derive(Message, Clone, Debug)]
pub struct FrameRendered {
    pub stats: FrameStats,
}

/// The image of an [`ImageView`](super::ImageView) camera: a texture in the
/// renderer's output format, and how its last frame went.
#[derive(Debug)]
pub struct ViewImage {
    pub target: Target,
    pub stats: Option<FrameStats>,
    pub error: Option<RenderError>,
}

/// The [`ImageView`](super::ImageView) cameras' images, by camera entity.
#[derive(Resource, Debug, Default)]
pub struct ViewImages(pub EntityHashMap<ViewImage>);

impl ViewImages {
    pub fn get(&self, camera: Entity) -> Option<&ViewImage> {
        self.0.get(&camera)
    }

    /// The camera's last image as sRGB RGBA8 (an output format of `Rgba8UnormSrgb`,
    /// as headless renderers have).
    pub fn read(
        &self,
        ctx: &crate::render::GpuContext,
        camera: Entity,
    ) -> Result<image::RgbaImage, GpuError> {
        let v = self
            .get(camera)
            .ok_or_else(|| GpuError::Readback("no image for that camera yet".into()))?;
        crate::render::readback::read_rgba8(ctx, &v.target.texture)
    }
}

/// Renders the [`ImageView`](super::ImageView) cameras' frames, in order, each as a
/// view of its own (`ViewId` 1, 2, ...), through the main output's renderer.
fn render_views(renderer: &mut Renderer, views: &ExtractedViews, images: &mut ViewImages) {
    images.0.retain(|e, _| views.0.iter().any(|(v, _)| v == e));
    for (k, (camera, frame)) in views.0.iter().enumerate() {
        let (w, h) = (frame.view.width.max(1), frame.view.height.max(1));
        let format = renderer.output_format();
        let image = images.0.entry(*camera).or_insert_with(|| ViewImage {
            target: new_view_target(renderer, format, w, h),
            stats: None,
            error: None,
        });
        if (image.target.texture.width(), image.target.texture.height()) != (w, h) {
            image.target = new_view_target(renderer, format, w, h);
        }
        match renderer.render_view(ViewId(k as u32 + 1), frame, &image.target.view) {
            Ok(stats) => {
                image.stats = Some(stats);
                image.error = None;
            }
            Err(e) => image.error = Some(e),
        }
    }
}

fn new_view_target(renderer: &Renderer, format: wgpu::TextureFormat, w: u32, h: u32) -> Target {
    Target::new(
        &renderer.context().device,
        "view image",
        format,
        w,
        h,
        wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC,
    )
}

pub fn render_frame(
    output: Option<ResMut<RenderOutput>>,
    frame: Res<ExtractedFrame>,
    views: Res<ExtractedViews>,
    mut images: ResMut<ViewImages>,
    mut last: ResMut<LastFrameStats>,
    messages: Option<ResMut<Messages<FrameRendered>>>,
) {
    let Some(mut output) = output else { return };
    if !views.0.is_empty() {
        let renderer = match output.as_mut() {
            RenderOutput::Headless(r) => &mut r.renderer,
            RenderOutput::Window(s) => &mut s.renderer,
        };
        render_views(renderer, &views, &mut images);
    }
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
    if let (Some(mut messages), Some(stats), None, None) =
        (messages, &last.stats, last.skipped, &last.error)
    {
        messages.write(FrameRendered {
            stats: stats.clone(),
        });
    }
}
