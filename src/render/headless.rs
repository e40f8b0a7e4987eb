//! Rendering without a window: into an offscreen texture read back as an image.

use super::context::{GpuContext, GpuError};
use super::readback::{OFFSCREEN_FORMAT, offscreen_target, read_rgba8, read_rgba16f};
use super::targets::Target;
use super::{FrameStats, RenderError, Renderer};
use crate::frame::FrameData;
use crate::hdr::HdrImage;

/// A renderer with its own offscreen output, resized to each frame's view.
#[derive(Debug)]
pub struct HeadlessRenderer {
    pub renderer: Renderer,
    output: Option<Target>,
}

impl HeadlessRenderer {
    pub fn new(ctx: &GpuContext) -> HeadlessRenderer {
        HeadlessRenderer {
            renderer: Renderer::new(ctx, OFFSCREEN_FORMAT),
            output: None,
        }
    }

    /// Renders a frame; the result stays on the GPU until [`Self::read_image`].
    pub fn render(&mut self, frame: &FrameData) -> Result<FrameStats, RenderError> {
        let (w, h) = (frame.view.width.max(1), frame.view.height.max(1));
        if self
            .output
            .as_ref()
            .is_none_or(|t| (t.texture.width(), t.texture.height()) != (w, h))
        {
            self.output = Some(offscreen_target(&self.renderer.context().device, w, h));
        }
        let output = self.output.as_ref().expect("created above");
        self.renderer.render(frame, &output.view)
    }

    /// Whether later frames keep their HDR radiance for [`Self::read_hdr`]
    /// ([`Renderer::set_keep_hdr`]); off by default, which saves a full-screen pass.
    pub fn keep_hdr(&mut self, keep: bool) {
        self.renderer.set_keep_hdr(keep);
    }

    /// The last rendered frame as sRGB RGBA8.
    pub fn read_image(&self) -> Result<image::RgbaImage, GpuError> {
        let output = self
            .output
            .as_ref()
            .ok_or_else(|| GpuError::Readback("nothing rendered yet".into()))?;
        read_rgba8(self.renderer.context(), &output.texture)
    }

    /// The last frame's HDR radiance before exposure and tonemapping (lit views only,
    /// rendered after [`HeadlessRenderer::keep_hdr`]`(true)`).
    pub fn read_hdr(&self) -> Result<HdrImage, GpuError> {
        let t = self
            .renderer
            .targets()
            .ok_or_else(|| GpuError::Readback("nothing rendered yet".into()))?;
        if !self.renderer.hdr_kept() {
            return Err(GpuError::Readback(
                "the last frame kept no HDR radiance: render it after keep_hdr(true) \
                 (otherwise deferred lighting tonemaps straight into the output)"
                    .into(),
            ));
        }
        Ok(HdrImage::from_rgba(
            t.width,
            t.height,
            &read_rgba16f(
                self.renderer.context(),
                &t.hdr_if_any()
                    .ok_or_else(|| GpuError::Readback("the last frame had no HDR target".into()))?
                    .texture,
            )?,
        ))
    }
}
