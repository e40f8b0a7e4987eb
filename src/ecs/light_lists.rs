//! [`LamplightSet::LightLists`](super::LamplightSet::LightLists): per-object light lists
//! for the frame, updated from the slot tables' changes.
//!
//! The lists are indexed like the tables: object `i` is slot `i` of
//! [`SlotTable<InstanceData>`] and its entries are slots of [`SlotTable<LightData>`]. Slots
//! only exist once extraction has updated the tables (spawns append, despawns swap-remove),
//! so the lists are computed after that and before the frame is built, from the slots the
//! tables report as written since the last frame ([`SlotTable::changed_slots`]).

use super::components::EcsStats;
use super::extract::SlotTable;
use crate::frame::{InstanceData, LightData};
use crate::lights::LightListBuilder;
use crate::math::Aabb;
use bevy_ecs::prelude::*;

/// The [`LightListBuilder`] behind the frame's
/// [`object_lights`](crate::frame::FrameData::object_lights), and the instance bounds it
/// reads, by slot.
#[derive(Resource, Debug, Default)]
pub struct LightListState {
    builder: LightListBuilder,
    bounds: Vec<Aabb>,
    built: bool,
}

impl LightListState {
    /// The builder: its [`lists`](LightListBuilder::lists), [`stats`](LightListBuilder::stats)
    /// and [`generation`](LightListBuilder::generation).
    pub fn builder(&self) -> &LightListBuilder {
        &self.builder
    }
}

/// Brings the light lists up to date with the instance and light tables, which
/// extraction has just written. The first run rebuilds; later runs pass the written slots
/// to [`LightListBuilder::update`], which compares them with what it saw last (so a slot
/// rewritten with new colour or material, or unchanged bounds, costs nothing more) and
/// patches only the affected lists. A frame in which no slot was written does nothing.
pub fn update_light_lists(
    instances: Res<SlotTable<InstanceData>>,
    lights: Res<SlotTable<LightData>>,
    mut state: ResMut<LightListState>,
    mut stats: ResMut<EcsStats>,
) {
    let state = &mut *state;
    let (written_instances, written_lights) = (instances.changed_slots(), lights.changed_slots());
    let n = instances.len();
    let unchanged = written_instances.is_empty()
        && written_lights.is_empty()
        && state.builder.counts() == (n, lights.len());
    if state.built && unchanged {
        stats.light_lists_updated = 0;
        stats.light_lists_rebuilt = false;
        return;
    }
    let values = instances.values();
    if state.built {
        state.bounds.resize(n, Aabb::EMPTY);
        for &s in written_instances {
            if let Some(b) = state.bounds.get_mut(s as usize) {
                *b = values[s as usize].bounds;
            }
        }
        state.builder.update(
            &state.bounds,
            lights.values(),
            written_instances,
            written_lights,
        );
    } else {
        state.bounds.clear();
        state.bounds.extend(values.iter().map(|i| i.bounds));
        state.builder.rebuild(&state.bounds, lights.values());
        state.built = true;
    }
    let built = state.builder.stats();
    stats.light_lists_updated = built.lists_rewritten;
    stats.light_lists_rebuilt = built.full_rebuild;
}
