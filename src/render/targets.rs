//! Screen-sized textures of a view: the G-buffer and the HDR lighting target, taken
//! from the renderer's [`TexturePool`].

use super::gbuffer::{ALBEDO_FORMAT, DEPTH_FORMAT, NORMAL_MATERIAL_FORMAT, SURFACE_FORMAT};
use super::graph::TexturePool;
use super::graph::pool::TextureKey;
use std::sync::atomic::{AtomicU64, Ordering};

/// Ids of targets and target sets: bind groups are cached by them.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

pub(crate) fn next_id() -> u64 {
    NEXT_ID.fetch_add(1, Ordering::Relaxed)
}

pub const HDR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

/// A texture with its default view.
#[derive(Debug)]
pub struct Target {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    /// Unique for the process: what bind groups that bind it are cached by.
    pub id: u64,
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
            // An sRGB texture can also be read as the encoded bytes (`Target::encoded`).
            view_formats: &[format.remove_srgb_suffix()][..format.is_srgb() as usize],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Target {
            texture,
            view,
            id: next_id(),
        }
    }

    pub fn key(&self) -> TextureKey {
        TextureKey {
            format: self.texture.format(),
            width: self.texture.width(),
            height: self.texture.height(),
            usage: self.texture.usage(),
        }
    }

    pub fn bytes(&self) -> u64 {
        self.key().bytes()
    }
}

/// The G-buffer (14 bytes per pixel) and the HDR accumulation target.
#[derive(Debug)]
pub struct FrameTargets {
    /// Changes whenever a target of the set is replaced.
    pub id: u64,
    pub width: u32,
    pub height: u32,
    pub albedo: Target,
    pub normal_material: Target,
    pub surface: Target,
    pub depth: Target,
    /// Only while the frame's graph writes HDR ([`FrameTargets::provide`]).
    hdr: Option<Target>,
    /// The G-buffer's baked target (`gbuffer::BAKED_FORMAT`), only while frames have
    /// lightmaps: rgb lightmap irradiance, a 1 where lightmapped.
    pub baked: Option<Target>,
    /// The G-buffer's emission target (`gbuffer::EMISSION_FORMAT`), only while frames
    /// draw materials with emissive textures: their emitted radiance.
    pub emission: Option<Target>,
    /// The denoised ambient occlusion (`passes::ssao::AO_FORMAT`), only while frames run
    /// the `ssao` pass.
    pub ao: Option<Target>,
    /// 1×1 stand-in bound where a lighting layout names the baked target but the frame
    /// has none (the shader variant without `LIGHTMAPS` never reads it).
    baked_placeholder: Target,
    /// The tiles shadow-mapped lights reach (`passes::shadow_stencil`), only while
    /// frames split by it.
    shadow_stencil: Option<Target>,
}

/// The HDR target's descriptor at a size.
pub(crate) fn hdr_key(width: u32, height: u32) -> TextureKey {
    TextureKey {
        format: HDR_FORMAT,
        width,
        height,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC
            | wgpu::TextureUsages::STORAGE_BINDING,
    }
}

impl FrameTargets {
    pub fn new(
        pool: &mut TexturePool,
        device: &wgpu::Device,
        width: u32,
        height: u32,
    ) -> FrameTargets {
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC;
        let mut get = |label, format, usage| {
            pool.acquire(
                device,
                label,
                TextureKey {
                    format,
                    width,
                    height,
                    usage,
                },
            )
        };
        FrameTargets {
            id: next_id(),
            width,
            height,
            albedo: get("gbuffer.albedo", ALBEDO_FORMAT, usage),
            normal_material: get("gbuffer.normal_material", NORMAL_MATERIAL_FORMAT, usage),
            surface: get("gbuffer.surface", SURFACE_FORMAT, usage),
            depth: get("gbuffer.depth", DEPTH_FORMAT, usage),
            hdr: None,
            baked: None,
            emission: None,
            ao: None,
            baked_placeholder: Target::new(
                device,
                "gbuffer.baked (placeholder)",
                super::gbuffer::BAKED_FORMAT,
                1,
                1,
                wgpu::TextureUsages::TEXTURE_BINDING,
            ),
            shadow_stencil: None,
        }
    }

    /// Allocates the HDR target and the shadow stencil when the frame uses them, and
    /// hands them back to the pool when it does not (a frame whose lighting tonemaps
    /// into the output needs no HDR target).
    pub fn provide(
        &mut self,
        pool: &mut TexturePool,
        device: &wgpu::Device,
        hdr: bool,
        stencil: bool,
    ) {
        let (w, h) = (self.width, self.height);
        let stencil_key = TextureKey {
            format: super::passes::shadow_stencil::STENCIL_FORMAT,
            width: w,
            height: h,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        };
        for (slot, want, key, label) in [
            (&mut self.hdr, hdr, hdr_key(w, h), "hdr"),
            (
                &mut self.shadow_stencil,
                stencil,
                stencil_key,
                "shadow stencil",
            ),
        ] {
            match (slot.is_some(), want) {
                (false, true) => *slot = Some(pool.acquire(device, label, key)),
                (true, false) => pool.release(slot.take().expect("checked")),
                _ => {}
            }
        }
    }

    /// The HDR target. The graph provides it to every frame with a pass that writes HDR.
    pub fn hdr(&self) -> &Target {
        self.hdr
            .as_ref()
            .expect("a frame whose passes write HDR has the HDR target (FrameTargets::provide)")
    }

    /// The HDR target, if this frame has one.
    pub fn hdr_if_any(&self) -> Option<&Target> {
        self.hdr.as_ref()
    }

    /// The shadow stencil, provided to frames split by it.
    pub fn shadow_stencil(&self) -> &Target {
        self.shadow_stencil
            .as_ref()
            .expect("a frame split by the shadow stencil has it (FrameTargets::provide)")
    }

    /// Hands the targets back to the pool (a resize, or a view that is gone).
    pub fn release(self, pool: &mut TexturePool) {
        for t in [self.albedo, self.normal_material, self.surface, self.depth]
            .into_iter()
            .chain(self.hdr)
            .chain(self.shadow_stencil)
            .chain(self.baked)
            .chain(self.emission)
            .chain(self.ao)
        {
            pool.release(t);
        }
    }

    /// GPU memory of the set.
    pub fn bytes(&self) -> u64 {
        [
            &self.albedo,
            &self.normal_material,
            &self.surface,
            &self.depth,
        ]
        .into_iter()
        .chain(&self.hdr)
        .chain(&self.shadow_stencil)
        .chain(&self.baked)
        .chain(&self.emission)
        .chain(&self.ao)
        .map(Target::bytes)
        .sum()
    }

    /// Puts `other` in the HDR target's place (a pass that read HDR wrote `other`);
    /// returns the one it replaces.
    pub fn swap_hdr(&mut self, other: Target) -> Target {
        self.hdr
            .replace(other)
            .expect("a pass that read HDR had it")
    }

    /// Creates or drops the baked target; true when it changed (bind groups that name
    /// it must be rebuilt).
    pub fn set_baked(&mut self, device: &wgpu::Device, on: bool) -> bool {
        if on == self.baked.is_some() {
            return false;
        }
        self.id = next_id();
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

    /// Creates or drops the emission target; true when it changed.
    pub fn set_emission(&mut self, device: &wgpu::Device, on: bool) -> bool {
        if on == self.emission.is_some() {
            return false;
        }
        self.id = next_id();
        self.emission = on.then(|| {
            Target::new(
                device,
                "gbuffer.emission",
                super::gbuffer::EMISSION_FORMAT,
                self.width,
                self.height,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            )
        });
        true
    }

    /// Creates or drops the ambient occlusion target; true when it changed.
    pub fn set_ao(&mut self, device: &wgpu::Device, on: bool) -> bool {
        if on == self.ao.is_some() {
            return false;
        }
        self.id = next_id();
        self.ao = on.then(|| {
            Target::new(
                device,
                "ambient occlusion",
                super::passes::ssao::AO_FORMAT,
                self.width,
                self.height,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            )
        });
        true
    }

    /// The ambient occlusion target, or a placeholder the shaders do not read (the view
    /// uniform's flag says whether the frame has AO).
    pub fn ao_view(&self) -> &wgpu::TextureView {
        &self.ao.as_ref().unwrap_or(&self.baked_placeholder).view
    }

    /// The emission target, or a black placeholder when the frame has none.
    pub fn emission_view(&self) -> &wgpu::TextureView {
        &self
            .emission
            .as_ref()
            .unwrap_or(&self.baked_placeholder)
            .view
    }

    /// The baked target, or the placeholder when the frame has none.
    pub fn baked_view(&self) -> &wgpu::TextureView {
        &self.baked.as_ref().unwrap_or(&self.baked_placeholder).view
    }
}
