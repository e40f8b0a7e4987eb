//! Rust mirrors of the WGSL structs. Their sizes are checked against naga's layout
//! of the shaders in `tests/shaders.rs`, so the two cannot drift.

use crate::frame::{FrameData, LightData, ViewData};
use crate::scene::{Assets, Material};
use bytemuck::{Pod, Zeroable};
use glam::{Mat3, Mat4, Vec3};

/// `View` in `shaders/common/view.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct ViewUniform {
    pub clip_from_world: [[f32; 4]; 4],
    pub world_from_view: [[f32; 4]; 4],
    pub view_from_world: [[f32; 4]; 4],
    pub camera_position: [f32; 4],
    pub ambient_exposure: [f32; 4],
    pub background: [f32; 4],
    pub size: [f32; 4],
    pub projection: [f32; 4],
    pub light_count: u32,
    pub debug_view: u32,
    /// [`crate::shading::Tonemap::index`].
    pub tonemap: u32,
    pub material_count: u32,
    pub depth_bounds: [f32; 4],
    /// x: bit 0 the G-buffer has the emission target; bit 1 forward passes shade the
    /// exact surface (`ViewSettings::exact_surface`).
    pub flags: [u32; 4],
}

pub use crate::shading::BACKGROUND;

impl ViewUniform {
    pub fn new(
        view: &ViewData,
        light_count: u32,
        material_count: u32,
        (slice_near, far): (f32, f32),
    ) -> ViewUniform {
        let s = &view.settings;
        let debug_view = crate::frame::DebugView::ALL
            .iter()
            .position(|v| *v == s.debug_view)
            .unwrap_or(0) as u32;
        ViewUniform {
            clip_from_world: view.clip_from_world().to_cols_array_2d(),
            world_from_view: view.world_from_view.to_cols_array_2d(),
            view_from_world: view.view_from_world.to_cols_array_2d(),
            camera_position: view.position().extend(view.near).to_array(),
            // Auto exposure's pass overwrites `.w` on the GPU; until then, its last value.
            ambient_exposure: s
                .ambient
                .extend(s.exposure.fixed_multiplier().unwrap_or(1.0))
                .to_array(),
            background: BACKGROUND.extend(1.0).to_array(),
            size: [
                view.width as f32,
                view.height as f32,
                1.0 / view.width.max(1) as f32,
                1.0 / view.height.max(1) as f32,
            ],
            projection: [
                view.clip_from_view.x_axis.x,
                view.clip_from_view.y_axis.y,
                0.0,
                0.0,
            ],
            light_count,
            debug_view,
            tonemap: s.tonemap.index(),
            material_count: material_count.max(1),
            depth_bounds: [far, slice_near, 0.0, 0.0],
            flags: [0; 4],
        }
    }
}

/// `Light` in `shaders/common/lights.wgsl`. Positions are relative to the camera.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuLight {
    pub position_range: [f32; 4],
    pub radiance_type: [f32; 4],
    pub direction_cos_outer: [f32; 4],
    pub params: [f32; 4],
    pub cull_sphere: [f32; 4],
}

/// Radius standing in for "everywhere" (directional lights) in culling tests.
pub const UNBOUNDED_RADIUS: f32 = 3.0e38;

impl GpuLight {
    pub fn new(l: &LightData, camera: Vec3) -> GpuLight {
        let range = if l.range.is_finite() {
            l.range
        } else {
            f32::MAX
        };
        GpuLight {
            position_range: (l.position - camera).extend(range).to_array(),
            radiance_type: l.radiance.extend(f32::from_bits(l.ty as u32)).to_array(),
            direction_cos_outer: l.direction.extend(l.cos_outer).to_array(),
            // y: 1 when the light is baked (skipped on lightmapped pixels)
            params: [l.cos_inner, if l.baked { 1.0 } else { 0.0 }, 0.0, 0.0],
            cull_sphere: match l.bounding_sphere() {
                Some((c, r)) => (c - camera).extend(r).to_array(),
                None => [0.0, 0.0, 0.0, UNBOUNDED_RADIUS],
            },
        }
    }
}

/// `ShadowMap` in `shaders/common/shadows.wgsl`: one shadow map (a spot light, a
/// point-light face or a cascade) as the lighting passes sample it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuShadowMap {
    pub clip_from_camera: [[f32; 4]; 4],
    pub viewport: [f32; 4],
    pub extent: [f32; 4],
    pub params: [f32; 4],
    pub split: [f32; 4],
}

/// `ShadowView` in `shaders/shadows/depth.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuShadowView {
    pub clip_from_camera: [[f32; 4]; 4],
    pub camera: [f32; 4],
}

/// `Material` in `shaders/common/material.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuMaterial {
    pub base_color: [f32; 4],
    pub emissive_roughness: [f32; 4],
    pub params: [f32; 4],
}

impl GpuMaterial {
    pub fn new(m: &Material) -> GpuMaterial {
        let kind = crate::render::scene_gpu::MaterialKind::of(m);
        // Emission through a texture comes from the maps (`MaterialMaps`), not the table.
        let emissive = if m.emissive_texture.is_some() {
            [0.0; 3]
        } else {
            m.emissive
        };
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        GpuMaterial {
            base_color: m.base_color,
            emissive_roughness: [emissive[0], emissive[1], emissive[2], m.roughness],
            params: [m.metallic, flag(kind.maps), flag(m.unlit), 0.0],
        }
    }

    /// The material table, never empty (the GPU binding needs one element).
    pub fn table(assets: &Assets) -> Vec<GpuMaterial> {
        let mut t: Vec<GpuMaterial> = assets.materials.iter().map(GpuMaterial::new).collect();
        if t.is_empty() {
            t.push(GpuMaterial::new(&Material::default()));
        }
        t
    }
}

/// `Instance` in `shaders/gbuffer/gbuffer.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuInstance {
    pub world_from_object: [[f32; 4]; 4],
    pub normal_from_object: [[f32; 4]; 3],
    pub ids: [u32; 4],
}

impl GpuInstance {
    pub fn new(world: &Mat4, material: u32) -> GpuInstance {
        let n = normal_matrix(&Mat3::from_mat4(*world));
        let col = |v: Vec3| [v.x, v.y, v.z, 0.0];
        GpuInstance {
            world_from_object: world.to_cols_array_2d(),
            normal_from_object: [col(n.x_axis), col(n.y_axis), col(n.z_axis)],
            ids: [material, 0, 0, 0],
        }
    }
}

/// The matrix that takes object-space normals to world space: `M⁻ᵀ`, or for a
/// (nearly) singular `M` the cofactor matrix
/// (`det · M⁻ᵀ`) with the sign of the determinant, scaled to a largest entry of 1. Unlike
/// `M⁻ᵀ` it stays finite for a singular `M` (a zero scale on one axis keeps the normals of
/// the faces that remain), and the shaders normalise the result anyway.
pub fn normal_matrix(m: &Mat3) -> Mat3 {
    let inv = m.inverse().transpose();
    if inv.is_finite() && inv.abs().to_cols_array().iter().all(|c| *c < 1e18) {
        return inv; // the usual case, bit for bit as before
    }
    let (x, y, z) = (m.x_axis, m.y_axis, m.z_axis);
    let cof = Mat3::from_cols(y.cross(z), z.cross(x), x.cross(y));
    let det = m.determinant();
    let cof = if det < 0.0 { -cof } else { cof };
    let scale = cof.abs().to_cols_array().into_iter().fold(0.0f32, f32::max);
    if scale.is_finite() && scale > 0.0 {
        cof * (1.0 / scale)
    } else {
        Mat3::IDENTITY
    }
}

/// Camera-relative GPU lights of a frame, never empty.
pub fn light_table(frame: &FrameData) -> Vec<GpuLight> {
    let cam = frame.view.position();
    let mut t: Vec<GpuLight> = frame.lights.iter().map(|l| GpuLight::new(l, cam)).collect();
    if t.is_empty() {
        t.push(GpuLight::zeroed());
    }
    t
}
