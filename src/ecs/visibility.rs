//! [`LamplightSet::Visibility`](super::LamplightSet::Visibility): frustum culling of mesh
//! entities, redone only when the camera, the render size or some bounds changed.

use super::components::*;
use crate::frame::ViewData;
use bevy_ecs::prelude::*;

/// Filter matching the entities that become instances of the frame.
pub type InstanceFilter = (With<Transform>, With<MeshHandle>, With<MaterialHandle>);

/// The entities whose [`WorldBounds`] intersect the view frustum, in no particular order.
/// Rewritten (and so marked changed) only when culling is recomputed. It may briefly
/// name entities that have since stopped being instances; extraction skips those.
#[derive(Resource, Clone, Debug, Default)]
pub struct VisibleEntities {
    pub entities: Vec<Entity>,
}

/// The view camera among `cameras`: the one with the smallest [`Entity`].
pub(crate) fn pick_camera<C, I: Iterator<Item = (Entity, C)>>(cameras: I) -> Option<(Entity, C)> {
    cameras.min_by_key(|(e, _)| *e)
}

/// The view of a camera entity rendered at `size`, with [`Camera::settings`] as they are
/// (see [`view_data_with`] for the feature components).
pub fn view_data(transform: &Transform, camera: &Camera, size: RenderSize) -> ViewData {
    view_data_with(transform, camera, (None, None), size)
}

/// A camera's feature components ([`CameraShadows`], [`CameraExposure`]), as queried.
pub type CameraFeatures = (
    Option<&'static CameraShadows>,
    Option<&'static CameraExposure>,
);

/// The view of a camera entity with its feature components, rendered at `size`.
pub fn view_data_with(
    transform: &Transform,
    camera: &Camera,
    (shadows, exposure): (Option<&CameraShadows>, Option<&CameraExposure>),
    size: RenderSize,
) -> ViewData {
    ViewData::new(
        transform.to_matrix(),
        camera.yfov,
        camera.near,
        size.width,
        size.height,
        camera.effective_settings(shadows, exposure),
    )
}

/// Culls instance entities against the view camera's frustum when the camera (its entity,
/// [`Transform`] or [`Camera`]), the [`RenderSize`], or the bounds or membership of some
/// instance changed; otherwise leaves [`VisibleEntities`] untouched. With no camera nothing
/// is visible. Entities with empty bounds are never visible.
#[allow(clippy::type_complexity)]
pub fn update_visibility(
    size: Res<RenderSize>,
    cameras: Query<(Entity, Ref<Transform>, Ref<Camera>), Without<ImageView>>,
    changed: Query<
        (),
        (
            InstanceFilter,
            Or<(
                Changed<WorldBounds>,
                Added<Transform>,
                Added<MeshHandle>,
                Added<MaterialHandle>,
            )>,
        ),
    >,
    instances: Query<(Entity, &WorldBounds), InstanceFilter>,
    mut visible: ResMut<VisibleEntities>,
    mut stats: ResMut<EcsStats>,
    mut last_camera: Local<Option<Option<Entity>>>,
) {
    let camera = pick_camera(cameras.iter().map(|(e, t, c)| (e, (t, c))));
    let camera_entity = camera.as_ref().map(|(e, _)| *e);
    let camera_changed = camera
        .as_ref()
        .is_some_and(|(_, (t, c))| t.is_changed() || c.is_changed());
    let recompute = *last_camera != Some(camera_entity)
        || camera_changed
        || size.is_changed()
        || !changed.is_empty();
    stats.visibility_recomputed = recompute;
    if !recompute {
        return;
    }
    *last_camera = Some(camera_entity);
    let visible = &mut visible.entities;
    visible.clear();
    if let Some((_, (transform, cam))) = camera {
        let frustum = view_data(&transform, &cam, *size).frustum();
        visible.extend(
            instances
                .iter()
                .filter(|(_, b)| !b.0.is_empty() && frustum.intersects_aabb(&b.0))
                .map(|(e, _)| e),
        );
    }
}
