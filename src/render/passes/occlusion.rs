//! The G-buffer's two-phase occlusion culling on the GPU (`render::geometry` prepares
//! the entries): `prepare` turns on the instances visible last frame before the first
//! draws, `cull` builds the depth pyramid of what they drew and writes the second
//! phase's draws.

use crate::render::geometry::OcclusionFrame;
use crate::render::shader_lib::{ShaderVariant, create_module};

pub const CULL: ShaderVariant = ShaderVariant::new("gbuffer/occlusion.wgsl", &[]);
pub const PYRAMID: ShaderVariant = ShaderVariant::new("gbuffer/hiz.wgsl", &[]);

#[derive(Debug)]
pub struct OcclusionPipelines {
    prepare: wgpu::ComputePipeline,
    cull: wgpu::ComputePipeline,
    from_depth: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
    cull_layout: wgpu::BindGroupLayout,
    depth_layout: wgpu::BindGroupLayout,
    reduce_layout: wgpu::BindGroupLayout,
    /// Nearest, clamped: the pyramid's gathers.
    point: wgpu::Sampler,
}

fn storage_texture(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format: wgpu::TextureFormat::R32Float,
            view_dimension: wgpu::TextureViewDimension::D2,
        },
        count: None,
    }
}

fn point_sampler_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::NonFiltering),
        count: None,
    }
}

fn pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    variant: &ShaderVariant,
    layout: &wgpu::BindGroupLayout,
    entry: &str,
) -> wgpu::ComputePipeline {
    let layout = super::pipeline_layout(device, variant.path, &[layout]);
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(variant.path),
        layout: Some(&layout),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

fn entry(binding: u32, resource: wgpu::BindingResource<'_>) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource }
}

impl OcclusionPipelines {
    pub fn new(device: &wgpu::Device) -> OcclusionPipelines {
        let compute = wgpu::ShaderStages::COMPUTE;
        let float = wgpu::TextureSampleType::Float { filterable: false };
        let cull_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("occlusion cull"),
            entries: &[
                super::uniform_entry(0),
                super::storage_entry(1, compute),
                super::storage_rw_entry(2, compute),
                super::storage_rw_entry(3, compute),
                super::storage_rw_entry(4, compute),
                super::storage_rw_entry(5, compute),
                super::texture_entry(6, float),
            ],
        });
        let depth_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("occlusion pyramid from depth"),
            entries: &[
                super::texture_entry(0, wgpu::TextureSampleType::Depth),
                storage_texture(2),
                point_sampler_entry(3),
            ],
        });
        let reduce_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("occlusion pyramid reduce"),
            entries: &[
                super::texture_entry(1, float),
                storage_texture(2),
                point_sampler_entry(3),
            ],
        });
        let cull_module = create_module(device, &CULL);
        let pyramid_module = create_module(device, &PYRAMID);
        OcclusionPipelines {
            prepare: pipeline(device, &cull_module, &CULL, &cull_layout, "cs_prepare"),
            cull: pipeline(device, &cull_module, &CULL, &cull_layout, "cs_cull"),
            from_depth: pipeline(device, &pyramid_module, &PYRAMID, &depth_layout, "cs_depth"),
            reduce: pipeline(
                device,
                &pyramid_module,
                &PYRAMID,
                &reduce_layout,
                "cs_reduce",
            ),
            cull_layout,
            depth_layout,
            reduce_layout,
            point: device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("occlusion pyramid"),
                ..Default::default()
            }),
        }
    }

    fn cull_group(&self, device: &wgpu::Device, occ: &OcclusionFrame) -> wgpu::BindGroup {
        let pyramid = occ.pyramid.create_view(&Default::default());
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("occlusion cull"),
            layout: &self.cull_layout,
            entries: &[
                entry(0, occ.params.as_entire_binding()),
                entry(1, occ.entries.as_entire_binding()),
                entry(2, occ.visible.as_entire_binding()),
                entry(3, occ.early.as_entire_binding()),
                entry(4, occ.late.as_entire_binding()),
                entry(5, occ.counts.as_entire_binding()),
                entry(6, wgpu::BindingResource::TextureView(&pyramid)),
            ],
        })
    }

    /// Before the first draws: the early arguments drawn only for the instances visible
    /// at the end of the view's last frame. Returns the group [`Self::cull`] binds too.
    pub fn prepare(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        occ: &OcclusionFrame,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) -> wgpu::BindGroup {
        let group = self.cull_group(device, occ);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("occlusion prepare"),
            timestamp_writes: timestamps,
        });
        pass.set_pipeline(&self.prepare);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(occ.count.div_ceil(64).max(1), 1, 1);
        drop(pass);
        group
    }

    /// After the first draws: the pyramid of `depth`, the test of every instance, the
    /// late arguments; then the counts copied out for the stats.
    pub fn cull(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        occ: &OcclusionFrame,
        cull_group: &wgpu::BindGroup,
        depth: &wgpu::TextureView,
    ) {
        let levels = occ.pyramid.mip_level_count();
        let mip = |l: u32| {
            occ.pyramid.create_view(&wgpu::TextureViewDescriptor {
                base_mip_level: l,
                mip_level_count: Some(1),
                ..Default::default()
            })
        };
        let mips: Vec<wgpu::TextureView> = (0..levels).map(mip).collect();
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("occlusion cull"),
            timestamp_writes: None,
        });
        for l in 0..levels {
            let size = occ
                .pyramid
                .size()
                .mip_level_size(l, wgpu::TextureDimension::D2);
            let group = if l == 0 {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("occlusion pyramid from depth"),
                    layout: &self.depth_layout,
                    entries: &[
                        entry(0, wgpu::BindingResource::TextureView(depth)),
                        entry(2, wgpu::BindingResource::TextureView(&mips[0])),
                        entry(3, wgpu::BindingResource::Sampler(&self.point)),
                    ],
                })
            } else {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("occlusion pyramid reduce"),
                    layout: &self.reduce_layout,
                    entries: &[
                        entry(1, wgpu::BindingResource::TextureView(&mips[l as usize - 1])),
                        entry(2, wgpu::BindingResource::TextureView(&mips[l as usize])),
                        entry(3, wgpu::BindingResource::Sampler(&self.point)),
                    ],
                })
            };
            pass.set_pipeline(if l == 0 {
                &self.from_depth
            } else {
                &self.reduce
            });
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(size.width.div_ceil(8), size.height.div_ceil(8), 1);
        }
        pass.set_pipeline(&self.cull);
        pass.set_bind_group(0, cull_group, &[]);
        pass.dispatch_workgroups(occ.count.div_ceil(64).max(1), 1, 1);
        drop(pass);
        if let Some(readback) = &occ.readback {
            encoder.copy_buffer_to_buffer(&occ.counts, 0, readback, 0, occ.counts.size());
        }
    }
}
