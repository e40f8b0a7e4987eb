//! The pass interface, for lamplight's own passes and a game's.

use super::{PassDecl, Resource};
use crate::frame::{AntiAliasing, AoMode, DebugView, FrameData, LightingMethod, ViewData};
use crate::render::counters::LightCounters;
use crate::render::passes::shadows::ShadowPlan;
use crate::render::scene_gpu::SceneGpu;
use crate::render::stats::FrameStats;
use crate::render::targets::FrameTargets;
use crate::render::timing::GpuTimer;

/// A pass of the frame graph. It declares, per frame, what it reads and writes (or why
/// it does not run), then records its commands from the [`PassContext`] that hands it
/// those resources.
pub trait Pass: std::fmt::Debug + Send + Sync {
    fn name(&self) -> &'static str;
    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl;
    fn record(&mut self, cx: &mut PassContext<'_>);
    /// After the frame's submission (`waited`: and its completion): read back what the
    /// frame measured into `stats`. Nothing by default.
    fn after_submit(&mut self, _device: &wgpu::Device, _waited: bool, _stats: &mut FrameStats) {}
}

/// A game's own pass ([`crate::render::Renderer::add_pass`]): any [`Pass`].
pub use Pass as CustomPass;

/// Where a game's pass goes in the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum InsertPoint {
    /// After lighting, on the HDR image (read [`Resource::HDR`], write it).
    AfterLighting,
    /// After tonemapping, on the display image (read [`Resource::DISPLAY`], write it).
    AfterTonemap,
    /// Last, after every built-in pass (debug views included).
    End,
}

/// Where lamplight's own passes sit relative to the [`InsertPoint`]s.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Stage {
    Lighting,
    Tonemap,
    Display,
}

/// What the renderer decided about a frame before building its graph.
#[derive(Debug)]
pub struct FramePlan<'a> {
    pub(crate) frame: &'a FrameData,
    pub(crate) method: LightingMethod,
    /// The lit image is shown (the final view or the light heat map).
    pub(crate) lit: bool,
    pub(crate) shadows: &'a ShadowPlan,
    /// The lighting variant's flags.
    pub(crate) flags: &'static [&'static str],
    /// The light-list shading splits by the shadow stencil.
    pub(crate) split: bool,
    /// The full-screen lighting writes the display image itself.
    pub(crate) fused: bool,
    /// The additive methods accumulate in f32 and resolve into HDR.
    pub(crate) resolves: bool,
    /// The adapter is a CPU (lavapipe): `auto` settings choose the cheaper side.
    pub(crate) cpu_adapter: bool,
}

impl FramePlan<'_> {
    pub fn frame(&self) -> &FrameData {
        self.frame
    }

    pub fn method(&self) -> LightingMethod {
        self.method
    }

    pub fn debug_view(&self) -> DebugView {
        self.frame.view.settings.debug_view
    }

    /// The anti-aliasing this frame runs, `auto` resolved for the adapter.
    pub fn anti_aliasing(&self) -> AntiAliasing {
        self.frame
            .view
            .settings
            .anti_aliasing
            .resolve(self.cpu_adapter)
    }

    /// The ambient occlusion mode this frame runs, `auto` resolved for the adapter.
    pub fn ao_mode(&self) -> AoMode {
        self.frame
            .view
            .settings
            .ambient_occlusion
            .mode
            .resolve(self.cpu_adapter)
    }

    /// Why an `auto` setting resolved to off on this adapter, naming the setting.
    pub(crate) fn auto_off_reason(&self, what: &str, cost: &str) -> String {
        format!("{what} `auto` is off on a CPU adapter, where {cost}; ask for it by name to run it")
    }

    /// Why lit passes do not run (a debug view replaces the lit image), if they do not.
    pub fn lit_skip(&self) -> Option<String> {
        (!self.lit).then(|| {
            format!(
                "debug view `{}` replaces the lit image",
                self.debug_view().name()
            )
        })
    }

    /// Why a pass of `method` does not run this frame, if it does not.
    pub(crate) fn method_skip(&self, method: LightingMethod) -> Option<String> {
        self.lit_skip().or_else(|| {
            (self.method != method).then(|| format!("lighting method is {}", self.method.name()))
        })
    }

    pub(crate) fn shadow_reads(&self) -> Option<Resource> {
        self.flags
            .contains(&"SHADOWS")
            .then_some(Resource::SHADOW_MAPS)
    }

    /// What every deferred lighting pass reads: the G-buffer, its baked target in
    /// frames with lightmaps, and the shadow maps when it samples them.
    pub(crate) fn deferred_reads(&self) -> PassDecl {
        PassDecl::new()
            .reads(Resource::GBUFFER)
            .reads(self.frame.lightmaps.is_some().then_some(Resource::BAKED))
            .reads(self.shadow_reads())
            .reads(
                crate::render::passes::ssao::skip(self)
                    .is_none()
                    .then_some(Resource::AO),
            )
    }

    /// A forward method's pass: it rasterises into HDR and depth itself.
    pub(crate) fn forward_decl(&self, method: LightingMethod) -> PassDecl {
        PassDecl::new()
            .reads(self.shadow_reads())
            .writes([Resource::HDR, Resource::DEPTH])
            .skip_if(self.method_skip(method))
    }

    /// Why an additive method's resolve does not run: it adds into HDR directly.
    pub(crate) fn no_resolve(&self) -> Option<String> {
        (!self.resolves).then(|| {
            "the adapter cannot blend Rgba32Float: lights add into the f16 HDR target directly"
                .to_string()
        })
    }

    /// Why the light-list shading is not split by the shadow stencil.
    pub(crate) fn stencil_skip(&self) -> Option<String> {
        self.lit_skip().or_else(|| {
            if !self.shadows.samples() {
                Some("no light samples a shadow map".into())
            } else if !matches!(
                self.method,
                LightingMethod::DeferredTiled | LightingMethod::DeferredClustered
            ) {
                Some(format!(
                    "{} has no light lists to flag tiles from",
                    self.method.name()
                ))
            } else {
                crate::render::passes::clustered::shadow_tiles_skip(
                    self.frame,
                    &self.shadows.light_shadows,
                )
            }
        })
    }

    /// What the full-screen lighting writes: the display image when fused, else HDR.
    pub(crate) fn shaded(&self) -> Resource {
        if self.fused {
            Resource::DISPLAY
        } else {
            Resource::HDR
        }
    }
}

/// What a pass records with: the device, the encoder, the frame, and the resources
/// it declared.
pub struct PassContext<'a> {
    pub(crate) device: &'a wgpu::Device,
    pub(crate) queue: &'a wgpu::Queue,
    pub(crate) encoder: &'a mut wgpu::CommandEncoder,
    pub(crate) plan: &'a FramePlan<'a>,
    pub(crate) scene: &'a SceneGpu,
    pub(crate) targets: &'a FrameTargets,
    pub(crate) view_layout: &'a wgpu::BindGroupLayout,
    pub(crate) view_group: &'a wgpu::BindGroup,
    /// The buffer behind the view uniform (auto exposure writes its multiplier there).
    pub(crate) view_buffer: &'a wgpu::Buffer,
    /// The view's auto-exposure state, in frames that auto-expose.
    pub(crate) exposure: Option<&'a crate::render::passes::auto_exposure::ExposureState>,
    pub(crate) counters: &'a LightCounters,
    pub(crate) timer: &'a mut GpuTimer,
    pub(crate) stats: &'a mut FrameStats,
    /// Where this pass writes the display image, and its format.
    pub(crate) display: Option<(&'a wgpu::TextureView, wgpu::TextureFormat)>,
    /// The display image an earlier pass wrote, for a pass that reads it.
    pub(crate) display_in: Option<&'a wgpu::TextureView>,
    /// A second HDR texture, for a pass that reads HDR and writes it.
    pub(crate) hdr_out: Option<&'a wgpu::TextureView>,
}

impl<'a> PassContext<'a> {
    pub fn device(&self) -> &wgpu::Device {
        self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        self.queue
    }

    pub fn frame(&self) -> &FrameData {
        self.plan.frame
    }

    /// The camera of this view.
    pub fn view(&self) -> &ViewData {
        &self.plan.frame.view
    }

    /// The view's size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.targets.width, self.targets.height)
    }

    /// A resource the pass declared as read: the version the pass before it wrote.
    /// Depth is `Depth32Float` (reverse-Z: 0 is infinitely far), HDR is
    /// `Rgba16Float`, the display image is the output format.
    pub fn read(&self, r: Resource) -> Option<&wgpu::TextureView> {
        match r {
            Resource::ALBEDO => Some(&self.targets.albedo.view),
            Resource::NORMAL_MATERIAL => Some(&self.targets.normal_material.view),
            Resource::SURFACE => Some(&self.targets.surface.view),
            Resource::DEPTH => Some(&self.targets.depth.view),
            Resource::BAKED => Some(self.targets.baked_view()),
            Resource::HDR => Some(&self.targets.hdr().view),
            Resource::DISPLAY => self.display_in,
            _ => None,
        }
    }

    /// A resource the pass declared as written, with its format.
    pub fn write(&self, r: Resource) -> Option<(&wgpu::TextureView, wgpu::TextureFormat)> {
        match r {
            Resource::HDR => Some((
                self.hdr_out.unwrap_or(&self.targets.hdr().view),
                crate::render::targets::HDR_FORMAT,
            )),
            Resource::DISPLAY => self.display,
            _ => None,
        }
    }

    /// Where a full-screen lighting pass writes ([`FramePlan::shaded`]).
    pub(crate) fn shade_target(&self) -> crate::render::passes::ShadeTarget<'a> {
        match (self.plan.fused, self.display) {
            (true, Some((view, format))) => {
                crate::render::passes::ShadeTarget::Display(view, format)
            }
            _ => crate::render::passes::ShadeTarget::Hdr,
        }
    }

    /// Group 0 of lamplight's own passes: the view uniform (`shaders/common/view.wgsl`)
    /// and the shadow resources, with its layout, for a pass that shares the camera.
    pub fn view_bind_group(&self) -> (&wgpu::BindGroupLayout, &wgpu::BindGroup) {
        (self.view_layout, self.view_group)
    }

    /// The encoder, and timestamp writes that time a render pass under `name` in the
    /// frame stats.
    pub fn encoder_timed(
        &mut self,
        name: &'static str,
    ) -> (
        &mut wgpu::CommandEncoder,
        Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        (self.encoder, self.timer.pass_writes(name))
    }

    pub fn encoder(&mut self) -> &mut wgpu::CommandEncoder {
        self.encoder
    }
}
