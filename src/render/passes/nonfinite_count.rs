//! Debug pass: counts NaN and infinite pixels of the HDR target on the GPU, when
//! `ViewSettings::count_nonfinite` asks; the count is `FrameStats::nonfinite_pixels`.

use crate::render::graph::pass::{FramePlan, Pass, PassContext};
use crate::render::graph::{PassDecl, Resource};
use crate::render::shader_lib::ShaderVariant;

pub const VARIANT: ShaderVariant = ShaderVariant::new("debug/nonfinite_count.wgsl", &[]);

/// The count's storage and readback buffers, shared by the pass and the renderer.
#[derive(Clone, Debug)]
pub struct NonfiniteCounter {
    buffer: wgpu::Buffer,
    readback: wgpu::Buffer,
}

impl NonfiniteCounter {
    pub fn new(device: &wgpu::Device) -> NonfiniteCounter {
        let buf = |label, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 4,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        NonfiniteCounter {
            buffer: buf("nonfinite count", U::STORAGE | U::COPY_DST | U::COPY_SRC),
            readback: buf("nonfinite count readback", U::MAP_READ | U::COPY_DST),
        }
    }

    /// The count of the last frame that ran the pass, after its submission completed.
    pub fn read(&self, device: &wgpu::Device) -> Option<u64> {
        let slice = self.readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely()).ok()?;
        let n = {
            let data = slice.get_mapped_range().ok()?;
            bytemuck::cast_slice::<u8, u32>(&data)[0] as u64
        };
        self.readback.unmap();
        Some(n)
    }
}

#[derive(Debug)]
pub struct NonfiniteCountPass {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    pub(crate) counter: NonfiniteCounter,
}

impl NonfiniteCountPass {
    pub fn new(device: &wgpu::Device) -> NonfiniteCountPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("nonfinite count"),
            entries: &[
                super::texture_entry(0, wgpu::TextureSampleType::Float { filterable: false }),
                super::storage_rw_entry(1, wgpu::ShaderStages::COMPUTE),
            ],
        });
        let module = crate::render::shader_lib::create_module(device, &VARIANT);
        let pipeline_layout = super::pipeline_layout(device, VARIANT.path, &[&layout]);
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(VARIANT.path),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("cs"),
            compilation_options: Default::default(),
            cache: None,
        });
        NonfiniteCountPass {
            pipeline,
            layout,
            counter: NonfiniteCounter::new(device),
        }
    }
}

impl Pass for NonfiniteCountPass {
    fn name(&self) -> &'static str {
        "nonfinite_count"
    }

    fn declare(&self, plan: &FramePlan<'_>) -> PassDecl {
        let skip = if plan.frame().view.settings.count_nonfinite {
            plan.lit_skip()
        } else {
            Some("not asked (ViewSettings::count_nonfinite)".into())
        };
        PassDecl::new()
            .reads([Resource::HDR])
            .writes([Resource::NONFINITE_COUNT])
            .skip_if(skip)
    }

    fn record(&mut self, cx: &mut PassContext<'_>) {
        let group = cx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("nonfinite count"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&cx.targets.hdr().view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: self.counter.buffer.as_entire_binding(),
                },
            ],
        });
        cx.encoder.clear_buffer(&self.counter.buffer, 0, None);
        let ts = cx.timer.compute_pass_writes("nonfinite_count");
        {
            let mut pass = cx.encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("nonfinite count"),
                timestamp_writes: ts,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(
                cx.targets.width.div_ceil(8),
                cx.targets.height.div_ceil(8),
                1,
            );
        }
        cx.encoder
            .copy_buffer_to_buffer(&self.counter.buffer, 0, &self.counter.readback, 0, 4);
    }
}
