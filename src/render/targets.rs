//! Screen-sized textures of a frame: the G-buffer and the HDR lighting target.

use super::gbuffer::{ALBEDO_FORMAT, DEPTH_FORMAT, NORMAL_MATERIAL_FORMAT};

pub const HDR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

/// A texture with its default view.
#[derive(Debug)]
pub struct Target {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

impl Target {
    pub fn new(
        device: &wgpu::Device,
        label: &str,
        format: wgpu::TextureFormat,
        width: u32,
        height: u32,
        usage: wgpu::TextureUsages,
    ) -> Target {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Target { texture, view }
    }
}

/// The G-buffer (12 bytes per pixel) and the HDR accumulation target.
#[derive(Debug)]
pub struct FrameTargets {
    pub width: u32,
    pub height: u32,
    pub albedo: Target,
    pub normal_material: Target,
    pub depth: Target,
    pub hdr: Target,
    /// The G-buffer's baked target (`gbuffer::BAKED_FORMAT`), only while frames have
    /// lightmaps: rgb lightmap irradiance, a 1 where lightmapped.
    pub baked: Option<Target>,
    /// 1×1 stand-in bound where a lighting layout names the baked target but the frame
    /// has none (the shader variant without `LIGHTMAPS` never reads it).
    baked_placeholder: Target,
    /// The tiles shadow-mapped lights reach (`passes::shadow_stencil`).
    pub shadow_stencil: Target,
}

impl FrameTargets {
    pub fn new(device: &wgpu::Device, width: u32, height: u32) -> FrameTargets {
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC;
        FrameTargets {
            width,
            height,
            albedo: Target::new(
                device,
                "gbuffer.albedo",
                ALBEDO_FORMAT,
                width,
                height,
                usage,
            ),
            normal_material: Target::new(
                device,
                "gbuffer.normal_material",
                NORMAL_MATERIAL_FORMAT,
                width,
                height,
                usage,
            ),
            depth: Target::new(device, "gbuffer.depth", DEPTH_FORMAT, width, height, usage),
            hdr: Target::new(
                device,
                "hdr",
                HDR_FORMAT,
                width,
                height,
                usage | wgpu::TextureUsages::STORAGE_BINDING,
            ),
            baked: None,
            baked_placeholder: Target::new(
                device,
                "gbuffer.baked (placeholder)",
                super::gbuffer::BAKED_FORMAT,
                1,
                1,
                wgpu::TextureUsages::TEXTURE_BINDING,
            ),
            shadow_stencil: Target::new(
                device,
                "shadow stencil",
                super::passes::shadow_stencil::STENCIL_FORMAT,
                width,
                height,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            ),
        }
    }

    /// Creates or drops the baked target; true when it changed (bind groups that name
    /// it must be rebuilt).
    pub fn set_baked(&mut self, device: &wgpu::Device, on: bool) -> bool {
        if on == self.baked.is_some() {
            return false;
        }
        self.baked = on.then(|| {
            Target::new(
                device,
                "gbuffer.baked",
                super::gbuffer::BAKED_FORMAT,
                self.width,
                self.height,
                wgpu::TextureUsages::RENDER_ATTACHMENT
                    | wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_SRC,
            )
        });
        true
    }

    /// The baked target, or the placeholder when the frame has none.
    pub fn baked_view(&self) -> &wgpu::TextureView {
        &self.baked.as_ref().unwrap_or(&self.baked_placeholder).view
    }
}
