//! [`LamplightSet::Bounds`](super::LamplightSet::Bounds): world-space bounds of meshes and
//! light volumes, recomputed only for entities whose inputs changed.

use super::components::*;
use crate::frame::LightData;
use crate::math::Aabb;
use crate::scene::LightKind;
use bevy_ecs::prelude::*;

/// The light an entity carries. An entity should carry one light component; if it has
/// several, a point light wins over a spot light over a directional light.
pub(crate) fn light_kind(
    point: Option<&PointLight>,
    spot: Option<&SpotLight>,
    directional: Option<&DirectionalLight>,
) -> Option<LightKind> {
    point
        .map(|&l| l.into())
        .or_else(|| spot.map(|&l| l.into()))
        .or_else(|| directional.map(|&l| l.into()))
}

/// The bounding sphere of a light's volume, `None` for directional lights.
pub fn light_volume(light: &LightData) -> Option<LightVolume> {
    let (center, radius) = light.bounding_sphere()?;
    Some(LightVolume { center, radius })
}

/// Recomputes [`WorldBounds`] of mesh entities whose [`Transform`] or [`MeshHandle`]
/// changed (or was just added). An unknown mesh id gives empty bounds.
#[allow(clippy::type_complexity)]
pub fn update_world_bounds(
    assets: Res<AssetStore>,
    mut meshes: Query<
        (&Transform, &MeshHandle, &mut WorldBounds),
        Or<(Changed<Transform>, Changed<MeshHandle>)>,
    >,
    mut stats: ResMut<EcsStats>,
) {
    let mut updated = 0;
    for (transform, mesh, mut bounds) in &mut meshes {
        let local = assets
            .0
            .meshes
            .get(mesh.0.0 as usize)
            .map_or(Aabb::EMPTY, |m| m.bounds);
        // Only a real change marks `WorldBounds` changed, so culling is not redone for
        // a transform that was written with its old value.
        bounds.set_if_neq(WorldBounds(local.transformed(&transform.to_matrix())));
        updated += 1;
    }
    stats.bounds_updated = updated;
}

/// Recomputes [`LightVolume`] of point and spot lights whose [`Transform`] or light
/// parameters changed (or were just added).
#[allow(clippy::type_complexity)]
pub fn update_light_volumes(
    mut lights: Query<
        (
            &Transform,
            Option<&PointLight>,
            Option<&SpotLight>,
            &mut LightVolume,
        ),
        (
            Or<(With<PointLight>, With<SpotLight>)>,
            Or<(Changed<Transform>, Changed<PointLight>, Changed<SpotLight>)>,
        ),
    >,
    mut stats: ResMut<EcsStats>,
) {
    let mut updated = 0;
    for (transform, point, spot, mut volume) in &mut lights {
        let Some(kind) = light_kind(point, spot, None) else {
            continue;
        };
        if let Some(v) = light_volume(&LightData::new(&kind, &transform.to_matrix())) {
            volume.set_if_neq(v);
        }
        updated += 1;
    }
    stats.light_volumes_updated = updated;
}
