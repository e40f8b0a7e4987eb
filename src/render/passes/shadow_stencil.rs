//! The shadow stencil: between a light-list pass's culling and its shading, marks the
//! 16×16 tiles whose lists hold a shadow-mapped light, so that the shading pass runs its
//! SHADOWS variant there and the cheaper plain variant everywhere else (see
//! `shaders/shadows/stencil.wgsl`). The two variants agree outside the marks: culling is
//! conservative, so a shadowed light listed in no cluster of a tile adds nothing there.
//!
//! Both the marks and the SHADOWS draw are scissored to the screen rectangle of the
//! shadowed lights' bounding spheres ([`shadow_scissor`]), so neither visits the rest
//! of the screen; the plain draw covers everything behind its stencil test.
//!
//! Tried instead: drawing the shading itself as tile quads, flagged tiles with one
//! variant and the rest with the other. lavapipe's cost per small quad made that pass
//! slower than two full-screen triangles behind an early stencil test.

use super::{pipeline_layout, storage_entry};
use crate::frame::{LightData, ViewData};
use crate::render::shader_lib::{ShaderVariant, create_module};
use crate::render::targets::FrameTargets;
use glam::{Vec2, Vec3};

pub const PATH: &str = "shadows/stencil.wgsl";
/// The stencil target's format: one bit of it is used.
pub const STENCIL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Stencil8;
/// The value the marks write.
pub const MARKED: u32 = 1;

fn face(compare: wgpu::CompareFunction, pass_op: wgpu::StencilOperation) -> wgpu::StencilFaceState {
    wgpu::StencilFaceState {
        compare,
        fail_op: wgpu::StencilOperation::Keep,
        depth_fail_op: wgpu::StencilOperation::Keep,
        pass_op,
    }
}

fn stencil_state(face: wgpu::StencilFaceState, write_mask: u32) -> wgpu::DepthStencilState {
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

/// A pixel rectangle: x, y, width, height.
pub type Scissor = [u32; 4];

/// The pixel rectangle that holds every pixel a shadow-mapped light's bounding sphere
/// covers (`light_shadows` per light as `ShadowPlan` has it), padded for rounding; the
/// whole screen when a sphere reaches the near plane or a shadowed light is unbounded.
pub fn shadow_scissor(v: &ViewData, lights: &[LightData], light_shadows: &[[u32; 8]]) -> Scissor {
    let full = [0, 0, v.width, v.height];
    let size = Vec2::new(v.width as f32, v.height as f32);
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    // f32 rounding of the view transform, relative to the magnitudes it adds.
    let translation = v.view_from_world.w_axis.truncate().length();
    for (i, l) in lights.iter().enumerate() {
        if light_shadows.get(i).is_none_or(|e| e[1] == 0) {
            continue;
        }
        let Some((c, r)) = l.bounding_sphere() else {
            return full;
        };
        let cv = v.view_from_world.transform_point3(c);
        let r = r * 1.01 + 1e-5 * (c.length() + translation);
        if !r.is_finite() || cv.z + r >= -v.near {
            return full;
        }
        for k in 0..8 {
            let corner = cv
                + r * Vec3::new(
                    if k & 1 == 0 { -1.0 } else { 1.0 },
                    if k & 2 == 0 { -1.0 } else { 1.0 },
                    if k & 4 == 0 { -1.0 } else { 1.0 },
                );
            let clip = v.clip_from_view * corner.extend(1.0);
            let ndc = Vec2::new(clip.x, clip.y) / clip.w;
            let px = Vec2::new((ndc.x + 1.0) * 0.5, (1.0 - ndc.y) * 0.5) * size;
            lo = lo.min(px);
            hi = hi.max(px);
        }
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return full;
    }
    let lo = (lo - 2.0).floor().clamp(Vec2::ZERO, size);
    let hi = (hi + 2.0).ceil().clamp(Vec2::ZERO, size);
    let (x0, y0, x1, y1) = (lo.x as u32, lo.y as u32, hi.x as u32, hi.y as u32);
    [x0, y0, x1 - x0, y1 - y0]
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

    /// Clears `targets.shadow_stencil` and marks the flagged ones of `tiles` tiles
    /// inside `scissor`; `group` binds the flags to [`Self::layout`].
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view_group: &wgpu::BindGroup,
        group: &wgpu::BindGroup,
        targets: &FrameTargets,
        tiles: u32,
        scissor: Scissor,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow stencil"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &targets.shadow_stencil.view,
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
        if scissor[2] == 0 || scissor[3] == 0 {
            return;
        }
        pass.set_pipeline(&self.pipeline);
        pass.set_stencil_reference(MARKED);
        pass.set_scissor_rect(scissor[0], scissor[1], scissor[2], scissor[3]);
        pass.set_bind_group(0, view_group, &[]);
        pass.set_bind_group(1, group, &[]);
        pass.draw(0..6 * tiles, 0..1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::ViewSettings;
    use crate::scene::LightKind;
    use glam::Mat4;

    fn view() -> ViewData {
        ViewData::new(Mat4::IDENTITY, 1.0, 0.1, 640, 360, ViewSettings::default())
    }

    fn point(at: Vec3, range: f32) -> LightData {
        let kind = LightKind::Point {
            color: Vec3::ONE,
            intensity: 1.0,
            range,
            radius: 0.0,
        };
        LightData::new(&kind, &Mat4::from_translation(at))
    }

    const SHADOWED: [u32; 8] = [0, 1, 2, 16, 0, 0, 0, 0];

    #[test]
    fn the_scissor_holds_the_sphere_and_not_the_whole_screen() {
        let v = view();
        let at = Vec3::new(1.0, 0.5, -10.0);
        let s = shadow_scissor(&v, &[point(at, 1.0)], &[SHADOWED]);
        assert!(s[2] > 0 && s[3] > 0 && s[2] < 640 && s[3] < 360, "{s:?}");
        // Points of the sphere's silhouette land inside.
        for d in [Vec3::X, Vec3::NEG_X, Vec3::Y, Vec3::NEG_Y] {
            let clip = v.clip_from_view * (at + d).extend(1.0);
            let ndc = Vec2::new(clip.x, clip.y) / clip.w;
            let px = Vec2::new((ndc.x + 1.0) * 320.0, (1.0 - ndc.y) * 180.0);
            assert!(
                px.x >= s[0] as f32 && px.x <= (s[0] + s[2]) as f32,
                "{px} {s:?}"
            );
            assert!(
                px.y >= s[1] as f32 && px.y <= (s[1] + s[3]) as f32,
                "{px} {s:?}"
            );
        }
    }

    #[test]
    fn a_sphere_at_the_near_plane_or_an_unbounded_light_takes_the_whole_screen() {
        let v = view();
        let around_camera = point(Vec3::new(0.0, 0.0, -0.5), 1.0);
        assert_eq!(
            shadow_scissor(&v, &[around_camera], &[SHADOWED]),
            [0, 0, 640, 360]
        );
        let sun = LightData::new(
            &LightKind::Directional {
                color: Vec3::ONE,
                illuminance: 1.0,
            },
            &Mat4::IDENTITY,
        );
        assert_eq!(shadow_scissor(&v, &[sun], &[SHADOWED]), [0, 0, 640, 360]);
        // Lights without a map do not count.
        let far = point(Vec3::new(0.0, 0.0, -10.0), 1.0);
        let s = shadow_scissor(&v, &[around_camera, far], &[[0; 8], SHADOWED]);
        assert!(s[2] < 640, "{s:?}");
    }
}
