//! Components and resources of the lamplight ECS integration.
//!
//! Authored components ([`Transform`], [`Camera`], [`MeshHandle`], [`MaterialHandle`] and
//! the three light types) are written by the user; computed components ([`WorldBounds`],
//! [`LightVolume`]) are inserted automatically as required components and kept up to date
//! by the systems in [`LamplightSet::Bounds`](super::LamplightSet::Bounds).

use crate::frame::{Exposure, FrameData, FrameLightmaps, ShadowConfig, ShadowFilter, ViewSettings};
use crate::math::Aabb;
use crate::scene::{Assets, LightKind, MaterialId, MeshId};
use bevy_ecs::prelude::*;
use glam::{Mat4, Quat, Vec3};
use std::sync::Arc;

/// World-space placement of an entity as translation, rotation and non-uniform scale (no hierarchy: this *is* the world transform).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Default for Transform {
    fn default() -> Self {
        Transform::IDENTITY
    }
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    /// Decomposes an affine matrix. Shear (which a TRS transform cannot express) is lost.
    pub fn from_matrix(m: Mat4) -> Transform {
        let (scale, rotation, translation) = m.to_scale_rotation_translation();
        Transform {
            translation,
            rotation,
            scale,
        }
    }

    /// The world-from-local matrix.
    pub fn to_matrix(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }

    pub fn from_translation(translation: Vec3) -> Transform {
        Transform {
            translation,
            ..Transform::IDENTITY
        }
    }

    pub fn from_xyz(x: f32, y: f32, z: f32) -> Transform {
        Transform::from_translation(Vec3::new(x, y, z))
    }

    pub fn from_rotation(rotation: Quat) -> Transform {
        Transform {
            rotation,
            ..Transform::IDENTITY
        }
    }

    pub fn from_scale(scale: Vec3) -> Transform {
        Transform {
            scale,
            ..Transform::IDENTITY
        }
    }

    pub fn with_translation(self, translation: Vec3) -> Transform {
        Transform {
            translation,
            ..self
        }
    }

    pub fn with_rotation(self, rotation: Quat) -> Transform {
        Transform { rotation, ..self }
    }

    pub fn with_scale(self, scale: Vec3) -> Transform {
        Transform { scale, ..self }
    }

    /// Rotates so that local -Z (where cameras look and lights shine) points at `target`.
    /// Leaves the rotation unchanged when `target` coincides with the translation.
    pub fn looking_at(self, target: Vec3, up: Vec3) -> Transform {
        self.looking_to(target - self.translation, up)
    }

    /// Rotates so that local -Z points along `direction`, with local +Y as close to `up`
    /// as possible. Leaves the rotation unchanged for a zero direction.
    pub fn looking_to(self, direction: Vec3, up: Vec3) -> Transform {
        let Some(back) = (-direction).try_normalize() else {
            return self;
        };
        let right = up
            .cross(back)
            .try_normalize()
            .unwrap_or_else(|| back.any_orthonormal_vector());
        let up = back.cross(right);
        let rotation = Quat::from_mat3(&glam::Mat3::from_cols(right, up, back));
        Transform { rotation, ..self }
    }

    /// The unit direction of local -Z in world space.
    pub fn forward(&self) -> Vec3 {
        self.rotation * Vec3::NEG_Z
    }
}

/// A perspective camera looking down its entity's local -Z; the view is the camera entity with the smallest [`Entity`] id (spawn exactly one).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(Transform)]
pub struct Camera {
    /// Vertical field of view in radians.
    pub yfov: f32,
    /// Near plane distance; the far plane is at infinity (reverse-Z).
    pub near: f32,
    /// What the view shows and how: `settings.exposure` is the camera's exposure
    /// (`spawn_scene` makes it the file's `lamplight_exposure` when it sets one; the
    /// CLI and the demo make it auto otherwise) and `settings.tonemap` its tonemap.
    pub settings: ViewSettings,
}

impl Default for Camera {
    /// 60° field of view, near plane 0.1, and the optional features off: no shadows and
    /// exposure 1.0 unless the entity has [`CameraShadows`] or [`CameraExposure`].
    fn default() -> Self {
        Camera {
            yfov: 60f32.to_radians(),
            near: 0.1,
            settings: ViewSettings {
                shadows: ShadowConfig {
                    filter: ShadowFilter::Off,
                    ..ShadowConfig::DEFAULT
                },
                exposure: Exposure::Manual(1.0),
                ..ViewSettings::default()
            },
        }
    }
}

impl Camera {
    /// The view settings the camera renders with: [`Camera::settings`] with the parts
    /// its feature components own replaced by theirs.
    pub fn effective_settings(
        &self,
        shadows: Option<&CameraShadows>,
        exposure: Option<&CameraExposure>,
    ) -> ViewSettings {
        let mut s = self.settings;
        if let Some(sh) = shadows {
            s.shadows = sh.0;
        }
        if let Some(e) = exposure {
            s.exposure = e.0;
        }
        s
    }
}

/// Camera feature: shadow maps, filtered and budgeted by the [`ShadowConfig`]. A camera
/// without it shows no shadows when spawned as [`Camera::default()`] (the feature
/// components replace their part of [`Camera::settings`]). Lights still need
/// [`CastsShadows`].
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(Camera)]
pub struct CameraShadows(pub ShadowConfig);

impl Default for CameraShadows {
    fn default() -> Self {
        CameraShadows(ShadowConfig::DEFAULT)
    }
}

/// Camera feature: exposure before tonemapping ([`Exposure::Auto`] meters the frame).
/// Without it a [`Camera::default()`] renders at exposure 1.0.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(Camera)]
pub struct CameraExposure(pub Exposure);

impl Default for CameraExposure {
    fn default() -> Self {
        CameraExposure(Exposure::Auto(Default::default()))
    }
}

/// Whether an entity is drawn (a mesh) or shines (a light). Required by meshes and
/// lights, visible by default; a hidden entity keeps its components and costs nothing
/// in the frame. Removing the component makes the entity visible again.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Visibility {
    #[default]
    Visible,
    Hidden,
}

impl Visibility {
    pub fn is_visible(v: Option<&Visibility>) -> bool {
        v != Some(&Visibility::Hidden)
    }
}

/// The mesh an entity draws, an index into the [`AssetStore`]; drawn only together with a [`MaterialHandle`].
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[require(Transform, Visibility, WorldBounds)]
pub struct MeshHandle(pub MeshId);

/// The material an entity's mesh is drawn with, an index into the [`AssetStore`].
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MaterialHandle(pub MaterialId);

/// An omnidirectional light at the entity's position (colour in linear RGB, intensity in candela).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(Transform, Visibility, LightVolume)]
pub struct PointLight {
    pub color: Vec3,
    pub intensity: f32,
    /// Distance at which the light's contribution reaches zero.
    pub range: f32,
    /// Radius of the spherical emitter (0 = a true point); soft shadows use it.
    pub radius: f32,
}

impl PointLight {
    /// A point light of `intensity` candela reaching to `range`, with no emitter radius.
    pub fn new(color: Vec3, intensity: f32, range: f32) -> PointLight {
        PointLight {
            color,
            intensity,
            range,
            radius: 0.0,
        }
    }
}

/// A cone light shining down the entity's local -Z (angles in radians from the axis, `inner < outer <= pi/2`).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(Transform, Visibility, LightVolume)]
pub struct SpotLight {
    pub color: Vec3,
    pub intensity: f32,
    pub range: f32,
    pub inner_angle: f32,
    pub outer_angle: f32,
    /// Radius of the spherical emitter (0 = a true point).
    pub radius: f32,
}

/// Makes the entity's light cast shadows (lights without it cast none).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CastsShadows(pub crate::frame::ShadowSettings);

/// A light at infinity shining down the entity's local -Z (illuminance in lux); only the rotation matters.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(Transform, Visibility)]
pub struct DirectionalLight {
    pub color: Vec3,
    pub illuminance: f32,
}

impl From<PointLight> for LightKind {
    fn from(l: PointLight) -> LightKind {
        LightKind::Point {
            color: l.color,
            intensity: l.intensity,
            range: l.range,
            radius: l.radius,
        }
    }
}

impl From<SpotLight> for LightKind {
    fn from(l: SpotLight) -> LightKind {
        LightKind::Spot {
            color: l.color,
            intensity: l.intensity,
            range: l.range,
            inner_angle: l.inner_angle,
            outer_angle: l.outer_angle,
            radius: l.radius,
        }
    }
}

impl From<DirectionalLight> for LightKind {
    fn from(l: DirectionalLight) -> LightKind {
        LightKind::Directional {
            color: l.color,
            illuminance: l.illuminance,
        }
    }
}

/// Computed: the world-space box of a mesh entity (empty until the bounds system has run, or when the mesh id is unknown).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct WorldBounds(pub Aabb);

/// Computed: the bounding sphere of a point light's range, or the tight sphere around a spot light's cone.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct LightVolume {
    pub center: Vec3,
    pub radius: f32,
}

/// A static instance lit by a lightmap: entry `.0` of [`LoadedLightmaps`]. It takes its
/// baked light from the lightmap and is not lit again by [`BakedLight`]s; other lights
/// still add theirs. Ignored while [`LoadedLightmaps`] is empty or lacks the entry, or
/// when the entry does not fit the mesh; the frame stats' `lightmaps_ignored` says why.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Lightmapped(pub u32);

/// A static shadow caster (`InstanceData::static_caster`): shadow maps keep its depth
/// apart from the dynamic casters', so moving those redraws only them. Spawned for the
/// glTF nodes marked `{"lamplight_static": true}`.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct StaticCaster;

/// A light whose light is in the lightmaps: [`Lightmapped`] instances skip it.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct BakedLight;

/// The lightmaps every extracted frame carries (see `bake::load_frame_lightmaps` and
/// `SceneApp::set_lightmaps`); `None`: no lightmaps, nothing is lightmapped.
#[derive(Resource, Clone, Debug, Default)]
pub struct LoadedLightmaps(pub Option<Arc<FrameLightmaps>>);

/// The environment map every extracted frame carries: the sky and its image-based
/// light (`crate::environment::Environment::load`); `None`: uniform ambient light.
#[derive(Resource, Clone, Debug, Default)]
pub struct LoadedEnvironment(pub Option<Arc<crate::environment::Environment>>);

/// A reflection probe at the entity's [`Transform`] translation (its `position` field is
/// ignored; an empty `name` becomes the entity's). The renderer captures it at run time
/// and validates it: a probe of zero or negative extent is left out with its
/// [`crate::probes::ProbeError`] in the frame stats' `probes.rejected`.
#[derive(Component, Clone, Debug, PartialEq)]
#[require(Transform)]
pub struct ReflectionProbe(pub crate::probes::ReflectionProbe);

/// The shared, append-only meshes, materials and textures that [`MeshHandle`] and [`MaterialHandle`] index.
#[derive(Resource, Clone, Debug, Default)]
pub struct AssetStore(pub Arc<Assets>);

/// The size in pixels of the image being rendered; sets the view's aspect ratio.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderSize {
    pub width: u32,
    pub height: u32,
}

impl Default for RenderSize {
    fn default() -> Self {
        RenderSize {
            width: 1280,
            height: 720,
        }
    }
}

/// The frame built by [`LamplightSet::Extract`](super::LamplightSet::Extract) for the renderer; `None` while there is no camera.
///
/// Rebuilt on every run from shared `Arc`s; to see what changed, compare the generations
/// (or `Arc::ptr_eq`) with the frame you last consumed rather than using change detection.
#[derive(Resource, Clone, Debug, Default)]
pub struct ExtractedFrame(pub Option<FrameData>);

/// A camera drawn after the main view into an image of its own (picture-in-picture, a
/// mirror, a minimap, a probe face), with its own [`Camera`] settings and size, through
/// the same renderer as the main view ([`crate::render::Renderer::render_view`]).
/// Such cameras render in ascending `order`, ties by entity, before the main camera
/// (the first camera without an `ImageView`, which goes to the
/// [`RenderOutput`](super::RenderOutput)), so the main view can use their images; each
/// culls the instances against its own frustum. Their frames are in [`ExtractedViews`], their images and stats in
/// [`ViewImages`](super::ViewImages).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
#[require(Camera)]
pub struct ImageView {
    pub width: u32,
    pub height: u32,
    pub order: i32,
}

/// The frames of the [`ImageView`] cameras, in render order.
#[derive(Resource, Clone, Debug, Default)]
pub struct ExtractedViews(pub Vec<(Entity, FrameData)>);

/// Work done by the lamplight systems in the last schedule run (counts of entities processed).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EcsStats {
    /// Mesh entities whose [`WorldBounds`] were recomputed.
    pub bounds_updated: usize,
    /// Point and spot lights whose [`LightVolume`] was recomputed.
    pub light_volumes_updated: usize,
    /// Instance slots inserted or rewritten with a different value; removals are not counted.
    pub instances_updated: usize,
    /// Light slots inserted or rewritten with a different value; removals are not counted.
    pub lights_updated: usize,
    /// Instances that survived frustum culling.
    pub visible: usize,
    /// Whether frustum culling ran, rather than reusing the previous result.
    pub visibility_recomputed: bool,
    /// Per-object light lists recomputed or patched; 0 when no instance bounds and no
    /// light volume changed.
    pub light_lists_updated: usize,
    /// Whether the light lists were rebuilt from scratch (the first frame, or when much
    /// changed at once).
    pub light_lists_rebuilt: bool,
}
