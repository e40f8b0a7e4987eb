//! [`LamplightSet::Extract`](super::LamplightSet::Extract): incremental instance and light
//! tables, and the [`FrameData`] handed to the renderer.

use super::bounds::light_kind;
use super::components::*;
use super::light_lists::LightListState;
use super::visibility::{
    CameraFeatures, InstanceFilter, VisibleEntities, pick_camera, view_data_with,
};
use crate::frame::{FrameData, InstanceData, LightData};
use bevy_ecs::entity::EntityHashMap;
use bevy_ecs::prelude::*;
use std::sync::Arc;

/// A dense table of per-entity values kept in sync incrementally: each entity owns one
/// slot, removal swap-removes (moving the last slot into the hole), and the values live
/// in an `Arc<Vec<T>>` that frames share until the next write (copy-on-write through
/// `Arc::make_mut`). Used for both [`InstanceData`] and [`LightData`].
#[derive(Resource, Clone, Debug)]
pub struct SlotTable<T: Clone + PartialEq + Send + Sync + 'static> {
    values: Arc<Vec<T>>,
    /// The owner of each slot.
    entities: Vec<Entity>,
    slots: EntityHashMap<u32>,
    generation: u64,
    layout_version: u64,
    dirty: bool,
    /// Slots written since the last commit.
    changed: Vec<u32>,
}

impl<T: Clone + PartialEq + Send + Sync + 'static> Default for SlotTable<T> {
    fn default() -> Self {
        SlotTable {
            values: Arc::default(),
            entities: Vec::new(),
            slots: EntityHashMap::default(),
            generation: 0,
            layout_version: 0,
            dirty: false,
            changed: Vec::new(),
        }
    }
}

impl<T: Clone + PartialEq + Send + Sync + 'static> SlotTable<T> {
    /// The values, one per slot.
    pub fn values(&self) -> &Arc<Vec<T>> {
        &self.values
    }

    /// The slot's owner, for each slot.
    pub fn entities(&self) -> &[Entity] {
        &self.entities
    }

    pub fn len(&self) -> usize {
        self.entities.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entities.is_empty()
    }

    pub fn slot(&self, entity: Entity) -> Option<u32> {
        self.slots.get(&entity).copied()
    }

    pub fn get(&self, entity: Entity) -> Option<&T> {
        self.slot(entity).map(|i| &self.values[i as usize])
    }

    /// Bumped by [`commit`](Self::commit) after any write; equal generations mean equal contents.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Bumped by every insertion and removal, i.e. whenever slot indices may have moved.
    pub fn layout_version(&self) -> u64 {
        self.layout_version
    }

    /// The slots whose value was written since the last [`commit`](Self::commit), in
    /// write order and possibly repeated: rewritten and appended slots, and the slot a
    /// removal moved the last value into. A removal from the end only shortens the table.
    /// Together with [`len`](Self::len) this says what changed, slot by slot.
    pub fn changed_slots(&self) -> &[u32] {
        &self.changed
    }

    /// Writes `entity`'s value, appending a slot for a new entity. Writing the value a slot
    /// already holds does nothing. Returns whether anything was written.
    pub fn upsert(&mut self, entity: Entity, value: T) -> bool {
        match self.slots.get(&entity) {
            Some(&i) if self.values[i as usize] == value => return false,
            Some(&i) => {
                Arc::make_mut(&mut self.values)[i as usize] = value;
                self.changed.push(i);
            }
            None => {
                let i = self.entities.len() as u32;
                self.slots.insert(entity, i);
                Arc::make_mut(&mut self.values).push(value);
                self.entities.push(entity);
                self.layout_version += 1;
                self.changed.push(i);
            }
        }
        self.dirty = true;
        true
    }

    /// Removes `entity`'s slot, if it has one, by moving the last slot into it.
    pub fn remove(&mut self, entity: Entity) -> bool {
        let Some(i) = self.slots.remove(&entity) else {
            return false;
        };
        let i = i as usize;
        Arc::make_mut(&mut self.values).swap_remove(i);
        self.entities.swap_remove(i);
        if let Some(&moved) = self.entities.get(i) {
            self.slots.insert(moved, i as u32);
            self.changed.push(i as u32);
        }
        self.layout_version += 1;
        self.dirty = true;
        true
    }

    /// Ends a frame's writes: bumps the generation if anything was written since the last
    /// commit, forgets the [`changed_slots`](Self::changed_slots), and reports whether
    /// anything was written.
    pub fn commit(&mut self) -> bool {
        self.changed.clear();
        let changed = std::mem::take(&mut self.dirty);
        if changed {
            self.generation = crate::frame::next_generation();
        }
        changed
    }
}

/// Drops the previous frame's [`ExtractedFrame`] so that, unless someone else still holds
/// its tables, this frame's table writes happen in place instead of copying.
pub fn release_previous_frame(mut frame: ResMut<ExtractedFrame>) {
    frame.0 = None;
}

/// An instance entity's extracted data.
type InstanceItem<'a> = (
    Entity,
    &'a Transform,
    &'a MeshHandle,
    &'a MaterialHandle,
    &'a WorldBounds,
    Option<&'a Lightmapped>,
    Option<&'a Visibility>,
    Has<StaticCaster>,
);

/// Brings the instance table up to date: removes entities that stopped being instances
/// (despawned, lost a required component, or [`Visibility::Hidden`]) and rewrites only
/// those whose [`Transform`], [`MeshHandle`], [`MaterialHandle`], [`WorldBounds`],
/// [`Lightmapped`], [`Visibility`] or [`StaticCaster`] changed to a different value.
#[allow(clippy::type_complexity)]
pub fn extract_instances(
    changed: Query<
        InstanceItem,
        (
            InstanceFilter,
            Or<(
                Changed<Transform>,
                Changed<MeshHandle>,
                Changed<MaterialHandle>,
                Changed<WorldBounds>,
                Changed<Lightmapped>,
                Changed<Visibility>,
                Changed<StaticCaster>,
            )>,
        ),
    >,
    all: Query<InstanceItem, InstanceFilter>,
    members: Query<(), InstanceFilter>,
    mut removed: (
        RemovedComponents<Transform>,
        RemovedComponents<MeshHandle>,
        RemovedComponents<MaterialHandle>,
        RemovedComponents<Lightmapped>,
        RemovedComponents<Visibility>,
        RemovedComponents<StaticCaster>,
    ),
    mut table: ResMut<SlotTable<InstanceData>>,
    mut stats: ResMut<EcsStats>,
) {
    let gone = removed
        .0
        .read()
        .chain(removed.1.read())
        .chain(removed.2.read());
    for entity in gone {
        // A component removed and re-added since the last run leaves the entity a member.
        if !members.contains(entity) {
            table.remove(entity);
        }
    }
    let mut updated = 0;
    // Members that lost their lightmap, their visibility (absent = visible) or their
    // StaticCaster are written again from their current components.
    let again: Vec<Entity> = removed
        .3
        .read()
        .chain(removed.4.read())
        .chain(removed.5.read())
        .collect();
    let again = again.into_iter().filter_map(|e| all.get(e).ok());
    for (entity, transform, mesh, material, bounds, lightmap, visibility, is_static) in
        changed.iter().chain(again)
    {
        if !Visibility::is_visible(visibility) {
            table.remove(entity);
            continue;
        }
        let instance = InstanceData {
            world: transform.to_matrix(),
            mesh: mesh.0,
            material: material.0,
            bounds: bounds.0,
            lightmap: lightmap.map(|l| l.0),
            static_caster: is_static,
        };
        updated += table.upsert(entity, instance) as usize;
    }
    stats.instances_updated = updated;
}

/// A light entity's extracted data: its light, transform, [`CastsShadows`],
/// [`BakedLight`] and [`Visibility`].
type LightItem<'a> = (
    Entity,
    &'a Transform,
    AnyOf<(&'a PointLight, &'a SpotLight, &'a DirectionalLight)>,
    Option<&'a CastsShadows>,
    Has<BakedLight>,
    Option<&'a Visibility>,
);

/// Brings the light table up to date: removes entities that stopped being lights or are
/// [`Visibility::Hidden`], and rewrites only those whose [`Transform`], light component,
/// [`CastsShadows`], [`BakedLight`] or [`Visibility`] changed to a different value (or
/// lost one of the last three).
#[allow(clippy::type_complexity)]
pub fn extract_lights(
    changed: Query<
        LightItem,
        Or<(
            Changed<Transform>,
            Changed<PointLight>,
            Changed<SpotLight>,
            Changed<DirectionalLight>,
            Changed<CastsShadows>,
            Changed<BakedLight>,
            Changed<Visibility>,
        )>,
    >,
    lights: Query<LightItem>,
    mut lost: (
        RemovedComponents<CastsShadows>,
        RemovedComponents<BakedLight>,
        RemovedComponents<Visibility>,
    ),
    members: Query<
        (),
        (
            With<Transform>,
            Or<(With<PointLight>, With<SpotLight>, With<DirectionalLight>)>,
        ),
    >,
    mut removed: (
        RemovedComponents<Transform>,
        RemovedComponents<PointLight>,
        RemovedComponents<SpotLight>,
        RemovedComponents<DirectionalLight>,
    ),
    mut table: ResMut<SlotTable<LightData>>,
    mut stats: ResMut<EcsStats>,
) {
    let gone = removed
        .0
        .read()
        .chain(removed.1.read())
        .chain(removed.2.read())
        .chain(removed.3.read());
    for entity in gone {
        if !members.contains(entity) {
            table.remove(entity);
        }
    }
    let mut updated = 0;
    let lost: Vec<Entity> = lost
        .0
        .read()
        .chain(lost.1.read())
        .chain(lost.2.read())
        .collect();
    let again = lost.iter().filter_map(|&e| lights.get(e).ok());
    for (entity, transform, (point, spot, directional), shadows, baked, visibility) in
        changed.iter().chain(again)
    {
        if !Visibility::is_visible(visibility) {
            table.remove(entity);
            continue;
        }
        // AnyOf guarantees one of the three.
        let Some(kind) = light_kind(point, spot, directional) else {
            continue;
        };
        let mut light = LightData::new(&kind, &transform.to_matrix());
        light.shadows = shadows.map(|s| s.0).unwrap_or_default();
        light.baked = baked;
        updated += table.upsert(entity, light) as usize;
    }
    stats.lights_updated = updated;
}

/// Indices into the instance table of the visible entities, rebuilt when the visible set or
/// the table's layout changed.
#[derive(Default)]
pub struct VisibleSlots {
    indices: Arc<Vec<u32>>,
    layout_version: Option<u64>,
}

/// A [`ReflectionProbe`] entity as the renderer takes it: at its transform's
/// translation, named after the component's name or else the entity.
fn probe_data(
    (entity, transform, probe): (Entity, &Transform, &ReflectionProbe),
) -> crate::probes::ReflectionProbe {
    let mut p = probe.0.clone();
    p.position = transform.translation;
    if p.name.is_empty() {
        p.name = format!("entity {entity}");
    }
    p
}

/// Commits both tables (bumping their generations if they were written) and assembles
/// [`ExtractedFrame`] from shared handles: the asset store, both tables, the visible
/// indices and the light lists are `Arc` clones, so an unchanged frame costs a few
/// reference-count increments.
#[allow(clippy::too_many_arguments)]
pub fn build_frame(
    assets: Res<AssetStore>,
    size: Res<RenderSize>,
    cameras: Query<(Entity, &Transform, &Camera, CameraFeatures), Without<ImageView>>,
    visible: Res<VisibleEntities>,
    mut instances: ResMut<SlotTable<InstanceData>>,
    mut lights: ResMut<SlotTable<LightData>>,
    light_lists: Res<LightListState>,
    lightmaps: Res<LoadedLightmaps>,
    environment: Res<LoadedEnvironment>,
    probes: Query<(Entity, &Transform, &ReflectionProbe)>,
    mut frame: ResMut<ExtractedFrame>,
    mut stats: ResMut<EcsStats>,
    mut slots: Local<VisibleSlots>,
) {
    instances.commit();
    lights.commit();
    if visible.is_changed() || slots.layout_version != Some(instances.layout_version()) {
        let mut indices: Vec<u32> = visible
            .entities
            .iter()
            .filter_map(|&e| instances.slot(e))
            .collect();
        indices.sort_unstable();
        slots.indices = Arc::new(indices);
        slots.layout_version = Some(instances.layout_version());
    }
    stats.visible = slots.indices.len();
    frame.0 = pick_camera(cameras.iter().map(|(e, t, c, f)| (e, (t, c, f)))).map(
        |(_, (transform, camera, features))| FrameData {
            view: view_data_with(transform, camera, features, *size),
            assets: assets.0.clone(),
            instances: instances.values().clone(),
            instances_generation: instances.generation(),
            visible: slots.indices.clone(),
            lights: lights.values().clone(),
            lights_generation: lights.generation(),
            object_lights: light_lists.builder().shared(),
            object_lights_generation: light_lists.builder().generation(),
            lightmaps: lightmaps.0.clone(),
            environment: environment.0.clone(),
            probes: Arc::new(probes.iter().map(probe_data).collect()),
        },
    );
}

/// Builds the frames of the [`ImageView`] cameras from the same tables as the main
/// frame, each culled against its own frustum, in render order.
#[allow(clippy::too_many_arguments)]
pub fn build_views(
    assets: Res<AssetStore>,
    cameras: Query<(Entity, &Transform, &Camera, &ImageView, CameraFeatures)>,
    instances: Res<SlotTable<InstanceData>>,
    lights: Res<SlotTable<LightData>>,
    light_lists: Res<LightListState>,
    lightmaps: Res<LoadedLightmaps>,
    environment: Res<LoadedEnvironment>,
    probes: Query<(Entity, &Transform, &ReflectionProbe)>,
    mut views: ResMut<ExtractedViews>,
) {
    let mut list: Vec<_> = cameras.iter().collect();
    list.sort_by_key(|(e, _, _, v, _)| (v.order, *e));
    views.0 = list
        .into_iter()
        .map(|(e, transform, camera, v, features)| {
            let size = RenderSize {
                width: v.width,
                height: v.height,
            };
            let view = view_data_with(transform, camera, features, size);
            let frustum = view.frustum();
            let visible: Vec<u32> = instances
                .values()
                .iter()
                .enumerate()
                .filter(|(_, i)| frustum.intersects_aabb(&i.bounds))
                .map(|(k, _)| k as u32)
                .collect();
            let frame = FrameData {
                view,
                assets: assets.0.clone(),
                instances: instances.values().clone(),
                instances_generation: instances.generation(),
                visible: Arc::new(visible),
                lights: lights.values().clone(),
                lights_generation: lights.generation(),
                object_lights: light_lists.builder().shared(),
                object_lights_generation: light_lists.builder().generation(),
                lightmaps: lightmaps.0.clone(),
                environment: environment.0.clone(),
                probes: Arc::new(probes.iter().map(probe_data).collect()),
            };
            (e, frame)
        })
        .collect();
}
