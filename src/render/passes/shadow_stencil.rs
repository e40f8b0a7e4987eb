//! The shadow stencil: between a light-list pass's culling and its shading, marks the
//! 16×16 tiles whose lists hold a shadow-mapped light, so that the shading pass runs its
//! SHADOWS variant there and the cheaper plain variant everywhere else (see
//! `shaders/shadows/stencil.wgsl`). The two variants agree outside the marks: culling is
//! conservative, so a shadowed light listed in no cluster of a tile adds nothing there.
//!
//! Tried instead: drawing the shading itself as tile quads, flagged tiles with one
//! variant and the rest with the other. lavapipe's cost per small quad made that pass
//! slower than two full-screen triangles behind an early stencil test.

use super::{pipeline_layout, storage_entry};
use crate::render::shader_lib::{ShaderVariant, create_module};
use crate::render::targets::FrameTargets;

pub const PATH: &str = "shadows/stencil.wgsl";
/// The stencil target's format: one bit of it is used.
pub const STENCIL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Stencil8;
/// The value the marks write.
pub const MARKED: u32 = 1;

pub(crate) fn face(
    compare: wgpu::CompareFunction,
    pass_op: wgpu::StencilOperation,
) -> wgpu::StencilFaceState {
    wgpu::StencilFaceState {
        compare,
        fail_op: wgpu::StencilOperation::Keep,
        depth_fail_op: wgpu::StencilOperation::Keep,
        pass_op,
    }
}

pub(crate) fn stencil_state(
    face: wgpu::StencilFaceState,
    write_mask: u32,
) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: STENCIL_FORMAT,
        depth_write_enabled: None,
        depth_compare: None,
        stencil: wgpu::StencilState {
            front: face,
            back: face,
            read_mask: 0xff,
            write_mask,
        },
        bias: wgpu::DepthBiasState::default(),
    }
}

/// Pipeline state of a full-screen pass that runs only where the stencil equals the
/// draw's reference.
pub fn stencil_equal() -> wgpu::DepthStencilState {
    stencil_state(
        face(wgpu::CompareFunction::Equal, wgpu::StencilOperation::Keep),
        0,
    )
}

/// The tile-marking pipeline, owned by a light-list pass.
#[derive(Debug)]
pub struct TileStencil {
    pipeline: wgpu::RenderPipeline,
    pub layout: wgpu::BindGroupLayout,
}

impl TileStencil {
    pub fn new(device: &wgpu::Device, view_layout: &wgpu::BindGroupLayout) -> TileStencil {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow stencil"),
            entries: &[storage_entry(0, wgpu::ShaderStages::VERTEX)],
        });
        let module = create_module(device, &ShaderVariant::new(PATH, &[]));
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(PATH),
            layout: Some(&pipeline_layout(device, PATH, &[view_layout, &layout])),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(stencil_state(
                face(
                    wgpu::CompareFunction::Always,
                    wgpu::StencilOperation::Replace,
                ),
                0xff,
            )),
            multisample: wgpu::MultisampleState::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        TileStencil { pipeline, layout }
    }

    /// Clears `targets.shadow_stencil` and marks the flagged ones of `tiles` tiles;
    /// `group` binds the flags to [`Self::layout`].
    pub fn draw(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        group: &wgpu::BindGroup,
        targets: &FrameTargets,
        tiles: u32,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow stencil"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &targets.shadow_stencil().view,
                depth_ops: None,
                stencil_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0),
                    store: wgpu::StoreOp::Store,
                }),
            }),
            timestamp_writes: timestamps,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_stencil_reference(MARKED);
        pass.set_bind_group(0, view_group, &[]);
        pass.set_bind_group(1, group, &[]);
        pass.draw(0..6 * tiles, 0..1);
    }
}
