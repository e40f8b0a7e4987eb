//! The renderer's gate on a frame's numbers: every instance, light and the view are
//! checked before anything is uploaded, and what cannot be drawn sensibly is ignored
//! (instances) or neutralised (lights: no radiance, so indices into the light table and
//! the light lists stay valid), each with an [`IgnoredEntity`] in the frame stats.
//! Values that are finite but beyond what f32 shading survives are clamped, also with
//! a warning.

use crate::frame::{FrameData, InstanceData, LightData, LightType, ShadowSettings, ViewData};
use crate::math::Aabb;
use glam::{Mat4, Vec3};
use serde::Serialize;
use std::sync::Arc;

/// Largest world-space coordinate drawn: squares and sums of products of such values
/// stay finite in f32 (1e15² = 1e30 < 3.4e38).
pub const MAX_COORD: f32 = 1e15;
/// Largest light radiance component (cd or lux times colour) kept; brighter is clamped.
pub const MAX_RADIANCE: f32 = 1e18;
/// Largest light range kept; longer is clamped.
pub const MAX_RANGE: f32 = 1e15;

/// What kind of entity a warning is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EntityKind {
    Instance,
    Light,
    View,
}

/// Why an entity was ignored or changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SanitizeReason {
    /// A transform (or a value derived from it) holds NaN or infinity.
    NonFiniteTransform,
    /// World-space bounds beyond [`MAX_COORD`].
    OutOfRange,
    /// A mesh or material id the frame's assets do not have.
    MissingAsset,
    /// Light colour or intensity NaN or infinite.
    NonFiniteIntensity,
    /// Light range NaN, zero or negative.
    InvalidRange,
    /// Spot cone cosines not finite or not ordered.
    InvalidCone,
    /// Camera field of view or near plane not usable; a default was used.
    InvalidProjection,
    /// Finite but too large for f32 shading; clamped.
    Clamped,
}

/// One entity the renderer ignored, neutralised or clamped this frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IgnoredEntity {
    pub kind: EntityKind,
    /// Index into `FrameData::instances` or `FrameData::lights` (0 for the view).
    pub index: usize,
    pub reason: SanitizeReason,
    /// Whether the entity is still drawn (clamped) rather than ignored.
    pub kept: bool,
}

fn finite_mat(m: &Mat4) -> bool {
    m.is_finite()
}

fn bounds_ok(b: &Aabb) -> Result<(), SanitizeReason> {
    if b.is_empty() {
        return Ok(());
    }
    if !(b.min.is_finite() && b.max.is_finite()) {
        return Err(SanitizeReason::NonFiniteTransform);
    }
    if b.min.abs().max_element() > MAX_COORD || b.max.abs().max_element() > MAX_COORD {
        return Err(SanitizeReason::OutOfRange);
    }
    Ok(())
}

fn check_instance(frame: &FrameData, i: &InstanceData) -> Result<(), SanitizeReason> {
    if !finite_mat(&i.world) {
        return Err(SanitizeReason::NonFiniteTransform);
    }
    if i.world.abs().to_cols_array().iter().any(|c| *c > MAX_COORD) {
        return Err(SanitizeReason::OutOfRange);
    }
    if frame.assets.meshes.get(i.mesh.0 as usize).is_none()
        || (i.material.0 as usize >= frame.assets.materials.len()
            && !frame.assets.materials.is_empty())
    {
        return Err(SanitizeReason::MissingAsset);
    }
    bounds_ok(&i.bounds)
}

/// A light that adds nothing: no radiance, tiny range, at the camera.
fn neutral_light(at: Vec3) -> LightData {
    LightData {
        ty: LightType::Point,
        position: at,
        direction: Vec3::NEG_Z,
        radiance: Vec3::ZERO,
        range: 1e-3,
        cos_inner: -1.0,
        cos_outer: -1.0,
        radius: 0.0,
        shadows: ShadowSettings::OFF,
        baked: false,
    }
}

/// `Err` to neutralise the light; `Ok` with the clamped light and whether it changed.
fn check_light(l: &LightData) -> Result<(LightData, bool), SanitizeReason> {
    if !l.radiance.is_finite() {
        return Err(SanitizeReason::NonFiniteIntensity);
    }
    let mut out = *l;
    let mut clamped = false;
    if l.ty != LightType::Directional {
        if !l.position.is_finite() {
            return Err(SanitizeReason::NonFiniteTransform);
        }
        if l.position.abs().max_element() > MAX_COORD {
            return Err(SanitizeReason::OutOfRange);
        }
        if l.range.is_nan() || l.range <= 0.0 {
            return Err(SanitizeReason::InvalidRange);
        }
        if l.range > MAX_RANGE {
            out.range = MAX_RANGE;
            clamped = true;
        }
        if !(l.radius.is_finite() && l.radius >= 0.0) {
            out.radius = 0.0;
            clamped = true;
        }
    }
    if l.ty != LightType::Point {
        let d = l.direction;
        match d.try_normalize() {
            Some(n) if d.is_finite() => out.direction = n,
            _ => return Err(SanitizeReason::NonFiniteTransform),
        }
    }
    if l.ty == LightType::Spot
        && !(l.cos_inner.is_finite()
            && l.cos_outer.is_finite()
            && l.cos_outer < l.cos_inner
            && (-1.0..=1.0).contains(&l.cos_outer)
            && (-1.0..=1.0).contains(&l.cos_inner))
    {
        return Err(SanitizeReason::InvalidCone);
    }
    if l.radiance.abs().max_element() > MAX_RADIANCE || l.radiance.min_element() < 0.0 {
        out.radiance = l.radiance.clamp(Vec3::ZERO, Vec3::splat(MAX_RADIANCE));
        clamped = true;
    }
    Ok((out, clamped))
}

fn check_view(v: &ViewData) -> (ViewData, Vec<SanitizeReason>) {
    let mut reasons = Vec::new();
    let mut world = v.world_from_view;
    if !world.is_finite() || !world.inverse().is_finite() {
        world = Mat4::IDENTITY;
        reasons.push(SanitizeReason::NonFiniteTransform);
    } else if world.w_axis.truncate().abs().max_element() > MAX_COORD {
        world = Mat4::IDENTITY;
        reasons.push(SanitizeReason::OutOfRange);
    }
    let (mut yfov, mut near) = (v.yfov, v.near);
    if !(yfov.is_finite() && yfov > 1e-4 && yfov < std::f32::consts::PI - 1e-3) {
        yfov = 60f32.to_radians();
        reasons.push(SanitizeReason::InvalidProjection);
    }
    if !(near.is_finite() && near > 0.0 && near < MAX_COORD) {
        near = 0.1;
        reasons.push(SanitizeReason::InvalidProjection);
    }
    let projection_ok = v.clip_from_view.is_finite() && v.view_from_world.is_finite();
    if reasons.is_empty() && projection_ok {
        return (*v, reasons);
    }
    if reasons.is_empty() {
        reasons.push(SanitizeReason::InvalidProjection);
    }
    (
        ViewData::new(world, yfov, near, v.width, v.height, v.settings),
        reasons,
    )
}

/// The frame as the renderer draws it, and what was ignored or changed. Cheap when
/// nothing is wrong (the tables are shared, not copied); generations are kept, as the
/// result depends only on the input.
pub fn sanitize_frame(frame: &FrameData) -> (FrameData, Vec<IgnoredEntity>) {
    let mut warnings = Vec::new();
    let mut out = frame.clone();
    let (view, view_reasons) = check_view(&frame.view);
    for reason in view_reasons {
        warnings.push(IgnoredEntity {
            kind: EntityKind::View,
            index: 0,
            reason,
            kept: true,
        });
    }
    out.view = view;

    let bad: Vec<(usize, SanitizeReason)> = frame
        .instances
        .iter()
        .enumerate()
        .filter_map(|(i, inst)| check_instance(frame, inst).err().map(|r| (i, r)))
        .collect();
    if !bad.is_empty() {
        // Removed, with the visible list and the light lists renumbered.
        let mut new_index = vec![None; frame.instances.len()];
        for &(i, reason) in &bad {
            warnings.push(IgnoredEntity {
                kind: EntityKind::Instance,
                index: i,
                reason,
                kept: false,
            });
        }
        let mut kept = Vec::with_capacity(frame.instances.len() - bad.len());
        let mut bad_iter = bad.iter().map(|b| b.0).peekable();
        for (i, inst) in frame.instances.iter().enumerate() {
            if bad_iter.peek() == Some(&i) {
                bad_iter.next();
                continue;
            }
            new_index[i] = Some(kept.len() as u32);
            kept.push(*inst);
        }
        let lists = &frame.object_lights;
        out.object_lights = Arc::new(crate::lights::ObjectLightLists::from_lists(
            (0..frame.instances.len())
                .filter(|&i| new_index[i].is_some())
                .map(|i| {
                    if i < lists.len() {
                        lists.for_object(i).to_vec()
                    } else {
                        Vec::new()
                    }
                }),
        ));
        out.instances = Arc::new(kept);
        out.visible = Arc::new(
            frame
                .visible
                .iter()
                .filter_map(|&v| new_index.get(v as usize).copied().flatten())
                .collect(),
        );
    } else if frame
        .visible
        .iter()
        .any(|&v| v as usize >= frame.instances.len())
    {
        out.visible = Arc::new(
            frame
                .visible
                .iter()
                .copied()
                .filter(|&v| (v as usize) < frame.instances.len())
                .collect(),
        );
    }

    let mut lights: Option<Vec<LightData>> = None;
    for (i, l) in frame.lights.iter().enumerate() {
        let (replacement, warning) = match check_light(l) {
            Ok((_, false)) => continue,
            Ok((c, true)) => (c, (SanitizeReason::Clamped, true)),
            Err(r) => (neutral_light(Vec3::ZERO), (r, false)),
        };
        lights.get_or_insert_with(|| (*frame.lights).clone())[i] = replacement;
        warnings.push(IgnoredEntity {
            kind: EntityKind::Light,
            index: i,
            reason: warning.0,
            kept: warning.1,
        });
    }
    if let Some(lights) = lights {
        out.lights = Arc::new(lights);
    }
    (out, warnings)
}
