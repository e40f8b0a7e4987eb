//! Plain scene data: meshes, the material table, textures, and a loaded scene's
//! instances, lights and camera. No ECS and no GPU types live here.

mod arena;
mod gltf_import;
pub mod lod;
mod material;
pub mod texture;

pub use arena::{ArenaLayout, arena_light_position, arena_scene, uv_sphere};
pub use gltf_import::{SceneError, load_gltf, load_gltf_slice};
pub use material::{AlphaMode, Filter, Material, Sampler, TextureRef, UvTransform, Wrap};
pub use texture::{SurfaceSample, evaluate};

use crate::math::Aabb;
use glam::{Mat4, Vec3};

/// Index into [`Assets::meshes`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MeshId(pub u32);
/// Index into [`Assets::materials`]; this is the material ID stored in the G-buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MaterialId(pub u32);
/// Index into [`Assets::textures`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TextureId(pub u32);

/// One indexed triangle mesh with per-vertex position, normal and UV.
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    pub name: String,
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub uvs: Vec<[f32; 2]>,
    /// Lightmap UVs (glTF `TEXCOORD_1`), one per vertex, when the source has them.
    pub uv1: Option<Vec<[f32; 2]>>,
    /// MikkTSpace tangents (xyz, w = bitangent sign), from the file or generated for
    /// meshes drawn with a normal map.
    pub tangents: Option<Vec<[f32; 4]>>,
    pub indices: Vec<u32>,
    /// Object-space bounds of `positions`.
    pub bounds: Aabb,
    /// Simplified levels of detail, coarser and coarser (the full mesh is level 0 and
    /// not repeated here); empty when none were generated ([`lod::generate`]).
    pub lods: Vec<lod::MeshLod>,
}

impl MeshData {
    /// Builds a mesh, computing bounds, filling missing UVs with zeros and missing
    /// normals with area-weighted vertex normals.
    pub fn new(
        name: impl Into<String>,
        positions: Vec<[f32; 3]>,
        normals: Option<Vec<[f32; 3]>>,
        uvs: Option<Vec<[f32; 2]>>,
        indices: Vec<u32>,
    ) -> MeshData {
        let bounds = Aabb::from_points(positions.iter().map(|p| Vec3::from(*p)));
        let normals = normals.unwrap_or_else(|| generate_normals(&positions, &indices));
        let uvs = uvs.unwrap_or_else(|| vec![[0.0; 2]; positions.len()]);
        MeshData {
            name: name.into(),
            positions,
            normals,
            uvs,
            uv1: None,
            tangents: None,
            indices,
            bounds,
            lods: Vec::new(),
        }
    }
}

/// Area-weighted vertex normals; a vertex touching only degenerate triangles gets +Y.
pub fn generate_normals(positions: &[[f32; 3]], indices: &[u32]) -> Vec<[f32; 3]> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for t in indices.chunks_exact(3) {
        let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize];
        let (pa, pb, pc) = (
            Vec3::from(positions[a]),
            Vec3::from(positions[b]),
            Vec3::from(positions[c]),
        );
        let n = (pb - pa).cross(pc - pa); // length = 2 * area
        for i in [a, b, c] {
            acc[i] += n;
        }
    }
    acc.into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Y).to_array())
        .collect()
}

/// An RGBA8 image as its file stores it: sRGB-encoded where a material uses it for
/// colour, linear data otherwise (see [`material`](Material)).
#[derive(Clone, Debug)]
pub struct TextureData {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub rgba8: Vec<u8>,
}

/// Meshes, materials and textures, addressed by id. Append-only, so a renderer can
/// upload what it has not seen yet by comparing lengths.
#[derive(Clone, Debug, Default)]
pub struct Assets {
    pub meshes: Vec<MeshData>,
    pub materials: Vec<Material>,
    pub textures: Vec<TextureData>,
}

impl Assets {
    /// Upper bound on material IDs the G-buffer can address.
    pub const MAX_MATERIALS: usize = crate::render::gbuffer::MAX_MATERIALS;

    pub fn add_mesh(&mut self, mesh: MeshData) -> MeshId {
        self.meshes.push(mesh);
        MeshId(self.meshes.len() as u32 - 1)
    }

    pub fn add_material(&mut self, material: Material) -> MaterialId {
        self.materials.push(material);
        MaterialId(self.materials.len() as u32 - 1)
    }

    pub fn add_texture(&mut self, texture: TextureData) -> TextureId {
        self.textures.push(texture);
        TextureId(self.textures.len() as u32 - 1)
    }
}

/// A punctual light. Colours are linear RGB; intensities follow `KHR_lights_punctual`
/// (candela for point and spot, lux for directional).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    Point {
        color: Vec3,
        intensity: f32,
        range: f32,
        /// Radius of the spherical emitter; 0 is a true point. Soft shadows use it.
        radius: f32,
    },
    /// Cone angles in radians from the axis, `inner < outer <= pi/2`.
    Spot {
        color: Vec3,
        intensity: f32,
        range: f32,
        inner_angle: f32,
        outer_angle: f32,
        /// Radius of the spherical emitter; 0 is a true point.
        radius: f32,
    },
    Directional {
        color: Vec3,
        illuminance: f32,
    },
}

/// Radiant intensity below which an unbounded glTF light is cut off when it has no `range`.
pub const DEFAULT_LIGHT_CUTOFF: f32 = 1.0e-3;

/// The range at which a light of `intensity` candela falls to [`DEFAULT_LIGHT_CUTOFF`].
pub fn default_range(intensity: f32) -> f32 {
    (intensity.max(0.0) / DEFAULT_LIGHT_CUTOFF)
        .sqrt()
        .max(1.0e-3)
}

/// A mesh placed in the world with a material.
#[derive(Clone, Debug)]
pub struct SceneInstance {
    pub name: String,
    pub mesh: MeshId,
    pub material: MaterialId,
    pub world: Mat4,
}

/// A light placed in the world; it shines down its node's local -Z.
#[derive(Clone, Debug)]
pub struct SceneLight {
    pub name: String,
    pub kind: LightKind,
    pub world: Mat4,
}

/// A perspective camera looking down its node's local -Z.
#[derive(Clone, Debug)]
pub struct SceneCamera {
    pub name: String,
    pub world: Mat4,
    /// Vertical field of view in radians.
    pub yfov: f32,
    pub znear: f32,
    pub aspect: Option<f32>,
    /// The exposure the file asks for (camera or node extras
    /// `{"lamplight_exposure": 12.5}`, an EV100, or `"auto"`); `None`: not set (the
    /// CLI and the demo then auto-expose; `spawn_scene` keeps `ViewSettings`' default).
    pub exposure: Option<crate::frame::Exposure>,
}

impl SceneCamera {
    /// Vertical field of view of [`SceneCamera::framing`].
    pub const FRAMING_YFOV_DEGREES: f32 = 45.0;

    /// A camera that shows all of `bounds` at `aspect` (width / height): a
    /// three-quarter view from above and in front (+Z is front, +Y up: 35° to the
    /// right of the front, 25° above the centre's horizon) looking at the centre, just
    /// far enough back that every corner of the box falls inside both fields of view
    /// with a 5% margin, its near plane at half the distance to the nearest corner
    /// (the projection's far plane is at infinity). Empty bounds give
    /// [`SceneCamera::default`].
    pub fn framing(bounds: &Aabb, aspect: f32) -> SceneCamera {
        if bounds.is_empty() {
            return SceneCamera::default();
        }
        let center = bounds.center();
        let radius = bounds.half_extent().length().max(1e-3);
        let yfov = Self::FRAMING_YFOV_DEGREES.to_radians();
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let (tan_y, tan_x) = ((yfov * 0.5).tan(), (yfov * 0.5).tan() * aspect);
        let (azimuth, elevation) = (35f32.to_radians(), 25f32.to_radians());
        let dir = Vec3::new(
            azimuth.sin() * elevation.cos(),
            elevation.sin(),
            azimuth.cos() * elevation.cos(),
        );
        let right = Vec3::Y.cross(dir).normalize();
        let up = dir.cross(right);
        let corners = (0..8).map(|i| {
            let pick = |bit: u32, lo: f32, hi: f32| if i & bit == 0 { lo } else { hi };
            Vec3::new(
                pick(1, bounds.min.x, bounds.max.x),
                pick(2, bounds.min.y, bounds.max.y),
                pick(4, bounds.min.z, bounds.max.z),
            ) - center
        });
        // A corner `c` at depth `distance - c·dir` must satisfy |c·right| ≤ depth·tan_x
        // and |c·up| ≤ depth·tan_y.
        let margin = 1.05;
        let distance = corners
            .clone()
            .map(|c| {
                c.dot(dir) + margin * (c.dot(right).abs() / tan_x).max(c.dot(up).abs() / tan_y)
            })
            .fold(radius * 1e-2, f32::max);
        let nearest = corners
            .map(|c| distance - c.dot(dir))
            .fold(f32::INFINITY, f32::min);
        let eye = center + dir * distance;
        SceneCamera {
            name: "default (framing the scene's bounds)".into(),
            world: Mat4::look_at_rh(eye, center, Vec3::Y).inverse(),
            yfov,
            znear: (nearest * 0.5).max(radius * 1e-3),
            aspect: None,
            exposure: None,
        }
    }
}

/// The default light rig of a scene without lights ([`Scene::add_default_lights`]):
/// one directional key light of [`DEFAULT_KEY_ILLUMINANCE`] lux, slightly warm, from
/// above, in front and to the left (over the shoulder of [`SceneCamera::framing`]'s
/// camera), plus a uniform, slightly blue ambient of [`DEFAULT_AMBIENT`] nits (the
/// view's `ambient`, applied to diffuse albedo) as sky fill: a white surface facing
/// the key shows about 0.95 nits from it and 0.2 from the fill. Absolute values
/// matter little under auto exposure.
pub const DEFAULT_KEY_ILLUMINANCE: f32 = 3.0;
/// See [`DEFAULT_KEY_ILLUMINANCE`].
pub const DEFAULT_AMBIENT: Vec3 = Vec3::new(0.18, 0.2, 0.24);
/// Where the default key light comes from (it shines the other way).
pub const DEFAULT_KEY_FROM: Vec3 = Vec3::new(-0.45, 0.8, 0.4);

impl Default for SceneCamera {
    fn default() -> Self {
        SceneCamera {
            name: "default".into(),
            world: Mat4::look_at_rh(Vec3::new(0.0, 2.0, 6.0), Vec3::ZERO, Vec3::Y).inverse(),
            yfov: 60f32.to_radians(),
            znear: 0.1,
            aspect: None,
            exposure: None,
        }
    }
}

/// A node of the imported hierarchy, with its parent and composed world matrix.
#[derive(Clone, Debug)]
pub struct SceneNode {
    pub name: String,
    pub parent: Option<usize>,
    pub local: Mat4,
    pub world: Mat4,
}

/// A whole loaded scene: what a glTF file or the built-in demo describes.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    pub assets: Assets,
    pub nodes: Vec<SceneNode>,
    pub instances: Vec<SceneInstance>,
    pub lights: Vec<SceneLight>,
    pub cameras: Vec<SceneCamera>,
    /// Non-fatal problems met while building the scene (e.g. skipped orthographic cameras).
    pub warnings: Vec<String>,
    /// Indices into `instances` marked static for lightmap baking (glTF node extras
    /// `{"lamplight_static": true}`); see [`crate::bake`].
    pub static_instances: Vec<usize>,
    /// Indices into `lights` marked as baked into lightmaps (light or node extras
    /// `{"lamplight_baked": true}`); see [`crate::bake`].
    pub baked_lights: Vec<usize>,
    /// Lights that cast shadows, with their map resolution: light or node extras
    /// `{"lamplight_shadows": 2048}` (or `true` for [`DEFAULT_SHADOW_RESOLUTION`]).
    pub shadow_lights: Vec<(usize, u32)>,
    /// Reflection probes (node extras `{"lamplight_probe": {...}}`, schema in
    /// [`crate::probes`]); invalid ones are left out with a warning naming the node.
    pub probes: Vec<crate::probes::ReflectionProbe>,
}

/// Shadow-map resolution of a light whose extras say `"lamplight_shadows": true`.
pub const DEFAULT_SHADOW_RESOLUTION: u32 = 1024;

impl Scene {
    /// Aspect [`Scene::camera`] frames for when the scene has no camera.
    pub const DEFAULT_ASPECT: f32 = 16.0 / 9.0;

    /// The first camera, or one framing the scene's bounds at [`Scene::DEFAULT_ASPECT`].
    pub fn camera(&self) -> SceneCamera {
        self.camera_for_aspect(Self::DEFAULT_ASPECT)
    }

    /// The exposure a viewer of the scene uses: `requested`, else the first camera's
    /// (glTF extras `lamplight_exposure`), else auto.
    pub fn exposure_or(&self, requested: Option<crate::frame::Exposure>) -> crate::frame::Exposure {
        requested
            .or_else(|| self.cameras.first().and_then(|c| c.exposure))
            .unwrap_or(crate::frame::Exposure::AUTO)
    }

    /// The first camera, or [`SceneCamera::framing`] the scene's bounds at `aspect`.
    pub fn camera_for_aspect(&self, aspect: f32) -> SceneCamera {
        self.cameras
            .first()
            .cloned()
            .unwrap_or_else(|| SceneCamera::framing(&self.bounds(), aspect))
    }

    /// Makes the camera named `selector` (or, failing that, at that index) the first
    /// one, the camera everything renders from. The error lists the cameras.
    pub fn select_camera(&mut self, selector: &str) -> Result<(), String> {
        let i = self
            .cameras
            .iter()
            .position(|c| c.name == selector)
            .or_else(|| {
                selector
                    .parse::<usize>()
                    .ok()
                    .filter(|&i| i < self.cameras.len())
            });
        match i {
            Some(i) => {
                let c = self.cameras.remove(i);
                self.cameras.insert(0, c);
                Ok(())
            }
            None if self.cameras.is_empty() => {
                Err(format!("no camera `{selector}`: the scene has no cameras"))
            }
            None => Err(format!(
                "no camera `{selector}`; the scene's cameras: {}",
                self.cameras
                    .iter()
                    .enumerate()
                    .map(|(i, c)| format!("{i}: `{}`", c.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        }
    }

    /// Whether the scene brings its own light: a punctual light, or an instance with
    /// a uniformly emissive material (an area light such as a ceiling panel, which the
    /// reference and the baker see). Emissive *textures* are details (a helmet's
    /// displays), not lighting: a scene lit only by those gets the default rig.
    pub fn has_light_sources(&self) -> bool {
        !self.lights.is_empty()
            || self.instances.iter().any(|i| {
                self.assets
                    .materials
                    .get(i.material.0 as usize)
                    .is_some_and(|m| {
                        m.emissive_texture.is_none() && m.emissive.iter().any(|&c| c > 0.0)
                    })
            })
    }

    /// Adds the default rig's key light (see [`DEFAULT_KEY_ILLUMINANCE`]) to a scene
    /// without light sources ([`Scene::has_light_sources`]); returns whether it did. The
    /// caller sets the view's ambient to [`DEFAULT_AMBIENT`].
    pub fn add_default_lights(&mut self) -> bool {
        if self.has_light_sources() {
            return false;
        }
        let from = DEFAULT_KEY_FROM.normalize();
        let up = if from.y.abs() > 0.99 {
            Vec3::Z
        } else {
            Vec3::Y
        };
        self.lights.push(SceneLight {
            name: "default key light".into(),
            kind: LightKind::Directional {
                color: Vec3::new(1.0, 0.96, 0.9),
                illuminance: DEFAULT_KEY_ILLUMINANCE,
            },
            world: Mat4::look_at_rh(from, Vec3::ZERO, up).inverse(),
        });
        true
    }

    /// World-space bounds of every instance.
    pub fn bounds(&self) -> Aabb {
        self.instances.iter().fold(Aabb::EMPTY, |b, i| {
            b.union(
                &self.assets.meshes[i.mesh.0 as usize]
                    .bounds
                    .transformed(&i.world),
            )
        })
    }
}
