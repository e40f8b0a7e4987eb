//! Clustered deferred lighting: a compute pass assigns each light to the clusters
//! (32×32-pixel tiles × 16 exponential depth slices) its bounding sphere may touch,
//! then a full-screen pass shades each pixel from its cluster's list.

use super::{
    Variants, compute_pipeline, deferred_bindings, deferred_entries, fullscreen_pipeline,
    storage_entry, storage_rw_entry,
};
use crate::render::counters::LightCounters;
use crate::render::scene_gpu::SceneGpu;
use crate::render::shader_lib::ShaderVariant;
use crate::render::targets::{FrameTargets, HDR_FORMAT};

pub const ASSIGN: ShaderVariant = ShaderVariant::new("lighting/cluster_assign.wgsl", &[]);
pub const SHADE_PATH: &str = "lighting/clustered.wgsl";
pub const CLUSTER_TILE: u32 = 32;
pub const CLUSTER_SLICES: u32 = 16;
/// Lights a cluster holds before it falls back to looping over every light.
pub const CLUSTER_CAPACITY: u32 = 128;

#[derive(Debug)]
struct ClusterBuffers {
    counts: wgpu::Buffer,
    lights: wgpu::Buffer,
}

#[derive(Debug)]
pub struct ClusteredPass {
    assign: wgpu::ComputePipeline,
    assign_layout: wgpu::BindGroupLayout,
    shade_layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    shade: Variants<wgpu::RenderPipeline>,
    buffers: Option<(u64, ClusterBuffers)>,
    groups: Option<((u64, u64), wgpu::BindGroup, wgpu::BindGroup)>,
}

pub fn cluster_count(width: u32, height: u32) -> u32 {
    width.div_ceil(CLUSTER_TILE) * height.div_ceil(CLUSTER_TILE) * CLUSTER_SLICES
}

impl ClusteredPass {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> ClusteredPass {
        let cs = wgpu::ShaderStages::COMPUTE;
        let assign_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cluster assign"),
            entries: &[
                storage_entry(0, cs),
                storage_rw_entry(1, cs),
                storage_rw_entry(2, cs),
            ],
        });
        let fs = wgpu::ShaderStages::FRAGMENT;
        let mut entries = deferred_entries(fs);
        entries.push(storage_entry(6, fs));
        entries.push(storage_entry(7, fs));
        let shade_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("clustered"),
            entries: &entries,
        });
        ClusteredPass {
            assign: compute_pipeline(device, &ASSIGN, &[view_layout, &assign_layout]),
            assign_layout,
            shade_layout,
            view_layout: view_layout.clone(),
            shade: Variants::default(),
            buffers: None,
            groups: None,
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
        timer: &mut crate::render::timing::GpuTimer,
    ) -> [Option<u32>; 2] {
        if self.buffers.as_ref().map(|b| b.0) != Some(targets_version) {
            let n = cluster_count(targets.width, targets.height) as u64;
            let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
            let counts = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cluster counts"),
                size: n * 4,
                usage,
                mapped_at_creation: false,
            });
            let lights = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cluster lights"),
                size: n * CLUSTER_CAPACITY as u64 * 4,
                usage,
                mapped_at_creation: false,
            });
            self.buffers = Some((targets_version, ClusterBuffers { counts, lights }));
            self.groups = None;
        }
        let buffers = &self.buffers.as_ref().expect("just built").1;
        let key = (scene.bindings_version, targets_version);
        if self.groups.as_ref().map(|g| g.0) != Some(key) {
            let assign = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cluster assign"),
                layout: &self.assign_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: scene.lights.buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: buffers.counts.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: buffers.lights.as_entire_binding(),
                    },
                ],
            });
            let mut entries = deferred_bindings(targets, scene, counters);
            entries.push(wgpu::BindGroupEntry {
                binding: 6,
                resource: buffers.counts.as_entire_binding(),
            });
            entries.push(wgpu::BindGroupEntry {
                binding: 7,
                resource: buffers.lights.as_entire_binding(),
            });
            let shade = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("clustered"),
                layout: &self.shade_layout,
                entries: &entries,
            });
            self.groups = Some((key, assign, shade));
        }
        let (_, assign_group, shade_group) = self.groups.as_ref().expect("just built");
        encoder.clear_buffer(&buffers.counts, 0, None);
        let (ts, assign_slot) = timer.compute_pass_writes();
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("cluster assign"),
                timestamp_writes: ts,
            });
            pass.set_pipeline(&self.assign);
            pass.set_bind_group(0, view_group, &[]);
            pass.set_bind_group(1, assign_group, &[]);
            pass.dispatch_workgroups(scene.light_count.div_ceil(64).max(1), 1, 1);
        }
        let (layout, view_layout) = (&self.shade_layout, &self.view_layout);
        let pipeline = self.shade.get(flags, |f| {
            fullscreen_pipeline(
                device,
                &ShaderVariant::new(SHADE_PATH, f),
                &[view_layout, layout],
                HDR_FORMAT,
            )
        });
        let (ts, shade_slot) = timer.pass_writes();
        super::draw_fullscreen(
            encoder,
            "clustered lighting",
            pipeline,
            view_group,
            shade_group,
            &targets.hdr.view,
            ts,
        );
        [assign_slot, shade_slot]
    }
}
