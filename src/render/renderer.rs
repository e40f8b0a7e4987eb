//! The frame: shadows → G-buffer → lighting → tonemap (or a debug view), each pass
//! reported in [`FrameStats`] as run or skipped with the reason.

use super::context::GpuContext;
use super::gpu_types::ViewUniform;
use super::passes::{
    debug_view::DebugViewPass, gbuffer::GBufferPass, lighting::LightingPass, tonemap::TonemapPass,
    uniform_entry,
};
use super::scene_gpu::SceneGpu;
use super::stats::{FrameStats, PassStats};
use super::targets::FrameTargets;
use super::timing::GpuTimer;
use crate::frame::{DebugView, FrameData};
use std::time::Instant;

/// Renders [`FrameData`] into a colour target of the format given at creation.
#[derive(Debug)]
pub struct Renderer {
    ctx: GpuContext,
    output_format: wgpu::TextureFormat,
    view_buffer: wgpu::Buffer,
    view_group: wgpu::BindGroup,
    gbuffer: GBufferPass,
    lighting: LightingPass,
    tonemap: TonemapPass,
    debug_view: DebugViewPass,
    scene: SceneGpu,
    targets: Option<FrameTargets>,
    targets_version: u64,
    timer: GpuTimer,
}

struct Planned {
    name: &'static str,
    skip: Option<String>,
}

impl Renderer {
    /// Builds every pipeline up front, so the first frame does not pay for compilation.
    pub fn new(ctx: &GpuContext, output_format: wgpu::TextureFormat) -> Renderer {
        let device = &ctx.device;
        let view_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("view"),
            entries: &[uniform_entry(0)],
        });
        let view_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("view"),
            size: size_of::<ViewUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("view"),
            layout: &view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: view_buffer.as_entire_binding(),
            }],
        });
        Renderer {
            gbuffer: GBufferPass::new(device, &view_layout),
            lighting: LightingPass::new(device, &view_layout),
            tonemap: TonemapPass::new(device, &view_layout, output_format),
            debug_view: DebugViewPass::new(device, &view_layout, output_format),
            scene: SceneGpu::new(device, &ctx.queue),
            targets: None,
            targets_version: 0,
            timer: GpuTimer::new(ctx),
            view_buffer,
            view_group,
            output_format,
            ctx: ctx.clone(),
        }
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    pub fn output_format(&self) -> wgpu::TextureFormat {
        self.output_format
    }

    /// The G-buffer and HDR target of the last frame.
    pub fn targets(&self) -> Option<&FrameTargets> {
        self.targets.as_ref()
    }

    fn plan(frame: &FrameData) -> Vec<Planned> {
        let debug = frame.view.settings.debug_view;
        let lit_skip = (debug != DebugView::Final)
            .then(|| format!("debug view `{}` replaces the lit image", debug.name()));
        vec![
            Planned {
                name: "gbuffer",
                skip: None,
            },
            Planned {
                name: "lighting",
                skip: lit_skip.clone(),
            },
            Planned {
                name: "tonemap",
                skip: lit_skip,
            },
            Planned {
                name: "debug_view",
                skip: (debug == DebugView::Final).then(|| "the final view is selected".to_string()),
            },
        ]
    }

    /// Renders one frame into `output` and waits for the GPU to finish it.
    pub fn render(&mut self, frame: &FrameData, output: &wgpu::TextureView) -> FrameStats {
        let start = Instant::now();
        let (w, h) = (frame.view.width, frame.view.height);
        let mut stats = FrameStats {
            width: w,
            height: h,
            gbuffer_bytes_per_pixel: super::gbuffer::BYTES_PER_PIXEL,
            lights: frame.lights.len() as u32,
            ..Default::default()
        };
        let plan = Self::plan(frame);
        if w == 0 || h == 0 {
            stats.passes = plan
                .iter()
                .map(|p| PassStats {
                    name: p.name,
                    ran: false,
                    reason: Some("zero-sized output (minimised window)".into()),
                    ms: None,
                })
                .collect();
            return stats;
        }
        let device = &self.ctx.device;
        if self
            .targets
            .as_ref()
            .is_none_or(|t| (t.width, t.height) != (w, h))
        {
            self.targets = Some(FrameTargets::new(device, w, h));
            self.targets_version += 1;
        }
        stats.upload_bytes = self.scene.sync(device, &self.ctx.queue, frame);
        let uniform = ViewUniform::new(
            &frame.view,
            self.scene.light_count,
            self.scene.material_count,
            !self.output_format.is_srgb(),
        );
        self.ctx
            .queue
            .write_buffer(&self.view_buffer, 0, bytemuck::bytes_of(&uniform));
        stats.upload_bytes += size_of::<ViewUniform>() as u64;

        let targets = self.targets.as_ref().expect("created above");
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        self.timer.begin_frame();
        let mut slots = Vec::new();
        for p in &plan {
            if p.skip.is_some() {
                slots.push(None);
                continue;
            }
            let (ts, slot) = self.timer.pass_writes();
            slots.push(slot);
            match p.name {
                "gbuffer" => self.gbuffer.run(
                    device,
                    &mut encoder,
                    &self.view_group,
                    &self.scene,
                    targets,
                    ts,
                ),
                "lighting" => self.lighting.run(
                    device,
                    &mut encoder,
                    &self.view_group,
                    &self.scene,
                    targets,
                    self.targets_version,
                    ts,
                ),
                "tonemap" => self.tonemap.run(
                    device,
                    &mut encoder,
                    &self.view_group,
                    targets,
                    self.targets_version,
                    output,
                    ts,
                ),
                "debug_view" => self.debug_view.run(
                    device,
                    &mut encoder,
                    &self.view_group,
                    targets,
                    self.targets_version,
                    output,
                    ts,
                ),
                other => unreachable!("pass `{other}` planned but not wired"),
            }
        }
        self.timer.resolve(&mut encoder);
        self.ctx.queue.submit([encoder.finish()]);
        self.ctx.wait_idle();
        stats.wall_ms = start.elapsed().as_secs_f64() * 1e3;
        let times = self.timer.read(device);
        stats.passes = plan
            .into_iter()
            .zip(slots)
            .map(|(p, slot)| PassStats {
                name: p.name,
                ran: p.skip.is_none(),
                reason: p.skip,
                ms: slot.and_then(|s| times.get(s as usize).copied()),
            })
            .collect();
        stats.draws = self.scene.draws.len() as u32;
        stats.instances_drawn = self.scene.draws.iter().map(|d| d.instance_count).sum();
        stats.triangles = self
            .scene
            .draws
            .iter()
            .map(|d| {
                d.instance_count as u64 * self.scene.meshes[d.mesh as usize].index_count as u64 / 3
            })
            .sum();
        stats
    }
}
