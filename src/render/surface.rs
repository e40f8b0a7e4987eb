//! Presenting to a window surface.

use super::context::{GpuContext, GpuError};
use super::{FrameStats, RenderError, Renderer};
use crate::frame::FrameData;

/// A configured window surface with a renderer for its format.
#[derive(Debug)]
pub struct SurfaceOutput {
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    pub renderer: Renderer,
}

/// What happened to a frame presented to a surface.
#[derive(Debug)]
pub enum Presented {
    Shown(FrameStats),
    /// The renderer refused the frame or the GPU rejected it.
    Failed(RenderError),
    /// Nothing was drawn: zero-sized, occluded, timed out, or the surface was reconfigured.
    Skipped(&'static str),
}

impl SurfaceOutput {
    /// Configures `surface` (created from `ctx.instance`) at the window's size.
    pub fn new(
        ctx: &GpuContext,
        surface: wgpu::Surface<'static>,
        width: u32,
        height: u32,
    ) -> Result<SurfaceOutput, GpuError> {
        let mut config = surface
            .get_default_config(&ctx.adapter, width.max(1), height.max(1))
            .ok_or_else(|| {
                GpuError::NoAdapter("the adapter cannot present to this window".into())
            })?;
        let caps = surface.get_capabilities(&ctx.adapter);
        if let Some(srgb) = caps.formats.iter().copied().find(|f| f.is_srgb()) {
            config.format = srgb;
        }
        config.present_mode = wgpu::PresentMode::AutoVsync;
        // The anti-aliasing blend copies the pixels it leaves alone into the frame.
        config.usage |= caps.usages & wgpu::TextureUsages::COPY_DST;
        if width > 0 && height > 0 {
            surface.configure(&ctx.device, &config);
        }
        let mut renderer = Renderer::new(ctx, config.format);
        // The window does not wait for each frame: the CPU records the next while
        // the GPU draws this one.
        renderer.set_frames_in_flight(2);
        Ok(SurfaceOutput {
            surface,
            config,
            renderer,
        })
    }

    /// Follows a window resize; a zero size is remembered and rendering pauses.
    pub fn resize(&mut self, width: u32, height: u32) {
        self.config.width = width;
        self.config.height = height;
        if width > 0 && height > 0 {
            self.surface
                .configure(&self.renderer.context().device, &self.config);
        }
    }

    pub fn size(&self) -> (u32, u32) {
        (self.config.width, self.config.height)
    }

    /// Renders `frame` (whose view should match [`Self::size`]) and presents it.
    pub fn present(&mut self, frame: &FrameData) -> Presented {
        if self.config.width == 0 || self.config.height == 0 {
            return Presented::Skipped("zero-sized window");
        }
        let texture = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Timeout => return Presented::Skipped("surface timed out"),
            wgpu::CurrentSurfaceTexture::Occluded => return Presented::Skipped("window occluded"),
            _ => {
                self.surface
                    .configure(&self.renderer.context().device, &self.config);
                return Presented::Skipped("surface reconfigured");
            }
        };
        let view = texture
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        match self.renderer.render(frame, &view) {
            Ok(stats) => {
                self.renderer.context().queue.present(texture);
                Presented::Shown(stats)
            }
            Err(e) => Presented::Failed(e),
        }
    }
}
