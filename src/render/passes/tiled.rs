//! Tiled deferred lighting: one compute pass culls lights per 16×16 tile against the
//! tile's depth bounds and shades the tile's pixels from the list.

use super::{Variants, compute_pipeline, deferred_bindings, deferred_entries};
use crate::render::counters::LightCounters;
use crate::render::scene_gpu::SceneGpu;
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::FrameTargets;

pub const PATH: &str = "lighting/tiled.wgsl";
pub const TILE: u32 = 16;
/// Lights a tile holds before it falls back to looping over every light.
pub const TILE_CAPACITY: u32 = 1024;

#[derive(Debug)]
pub struct TiledPass {
    layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    pipelines: Variants<wgpu::ComputePipeline>,
    group: Option<((u64, u64), wgpu::BindGroup)>,
}

impl TiledPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> TiledPass {
        let mut entries = deferred_entries(wgpu::ShaderStages::COMPUTE);
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: 6,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::StorageTexture {
                access: wgpu::StorageTextureAccess::WriteOnly,
                format: crate::render::targets::HDR_FORMAT,
                view_dimension: wgpu::TextureViewDimension::D2,
            },
            count: None,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("tiled"),
            entries: &entries,
        });
        TiledPass {
            layout,
            view_layout: view_layout.clone(),
            pipelines: Variants::default(),
            group: None,
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        scene: &SceneGpu,
        targets: &FrameTargets,
        targets_version: u64,
        counters: &LightCounters,
        flags: &'static [&'static str],
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let key = (scene.bindings_version, targets_version);
        if self.group.as_ref().map(|g| g.0) != Some(key) {
            let mut entries = deferred_bindings(targets, scene, counters);
            entries.push(wgpu::BindGroupEntry {
                binding: 6,
                resource: wgpu::BindingResource::TextureView(&targets.hdr.view),
            });
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("tiled"),
                layout: &self.layout,
                entries: &entries,
            });
            self.group = Some((key, group));
        }
        let (layout, view_layout) = (&self.layout, &self.view_layout);
        let pipeline = self.pipelines.get(flags, |f| {
            compute_pipeline(device, &ShaderVariant::new(PATH, f), &[view_layout, layout])
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("tiled lighting"),
            timestamp_writes: timestamps,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, view_group, &[]);
        pass.set_bind_group(1, &self.group.as_ref().expect("just built").1, &[]);
        pass.dispatch_workgroups(
            targets.width.div_ceil(TILE),
            targets.height.div_ceil(TILE),
            1,
        );
    }
}
