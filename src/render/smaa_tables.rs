//! SMAA's lookup textures (Jimenez et al. 2012), generated here rather than shipped: the
//! orthogonal area texture (subsample offset 0, SMAA 1x) and the search texture. Both
//! are small, deterministic and built once per renderer (`passes::antialias`).
//!
//! An edge run is a horizontal run of top edges (or a vertical run of left edges; the
//! shader swaps the axes) through the pixel being weighted. The blend-weight pass finds
//! how far it runs on each side (`before`, `after` pixels) and what crosses it at each
//! end: a perpendicular edge in this pixel's row (`in`), in the neighbour's row across
//! the edge (`out`), both or neither. The shader reads the crossing edges at an end with
//! one bilinear fetch between the two rows, weighted 3/4 on this pixel's row, so
//! `round(4 * fetch)` is a [`Crossing`] code: 0 neither, 1 out, 3 in, 4 both.
//!
//! The silhouette (MLAA's revectorisation) runs from half a pixel across the edge at an
//! end with one crossing edge (into the row that edge lies in) to the edge at the run's
//! centre; an end with no crossing edge, or with both, stays on the edge. The area
//! between that line and the edge over this pixel, split into the part inside this
//! pixel's row and the part inside the neighbour's, is the pair of blend weights.

/// Distances tabulated per pattern: `before` and `after` from 0 to `AREA_DISTANCES - 1`
/// (the shader's search reaches 15 and 16; it clamps to the last entry).
pub const AREA_DISTANCES: u32 = 17;
/// Crossing codes per end (0..=4; 2 is never fetched).
pub const AREA_PATTERNS: u32 = 5;
/// The area texture's side: patterns × distances, start crossing and `before` along x,
/// end crossing and `after` along y.
pub const AREA_SIZE: u32 = AREA_PATTERNS * AREA_DISTANCES;
/// The search texture's side: `round(32 * own)` along x, `round(32 * crossing)` along y.
pub const SEARCH_SIZE: u32 = 33;

/// What one bilinear fetch of the search reads, in 32nds: the edge flags of a pair of
/// pixels (3/4 on the pixel nearer the run, 1/4 on the far one) in the run's row (7/8)
/// and the row across the edge (1/8). Every subset of the four sums differently, so
/// `round(32 * fetch)` names the flags: `21 near + 7 far + 3 near_across + far_across`.
pub fn search_code(near: bool, far: bool, near_across: bool, far_across: bool) -> u32 {
    21 * near as u32 + 7 * far as u32 + 3 * near_across as u32 + far_across as u32
}

/// What crosses an edge run at one of its ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crossing {
    /// A perpendicular edge in this pixel's row.
    pub inside: bool,
    /// One in the neighbour's row, across the run's edge.
    pub outside: bool,
}

impl Crossing {
    /// The code a fetch weighted 3/4 inside, 1/4 outside rounds to; `None` for 2.
    pub fn from_code(code: u32) -> Option<Crossing> {
        let (inside, outside) = match code {
            0 => (false, false),
            1 => (false, true),
            3 => (true, false),
            4 => (true, true),
            _ => return None,
        };
        Some(Crossing { inside, outside })
    }

    /// Height of the silhouette at this end, in pixels; positive into this pixel's row.
    fn height(self) -> f64 {
        match (self.inside, self.outside) {
            (true, false) => 0.5,
            (false, true) => -0.5,
            _ => 0.0,
        }
    }
}

/// The area between the silhouette of a run and its edge over this pixel (`[0, 1]` along
/// the edge; the run spans `[-before, after + 1]`): (inside this pixel's row, inside the
/// neighbour's row), each in 0..=0.5.
pub fn area(before: u32, after: u32, start: Crossing, end: Crossing) -> (f64, f64) {
    let x0 = -(before as f64);
    let x1 = after as f64 + 1.0;
    let centre = 0.5 * (x0 + x1);
    let mut inside = 0.0;
    let mut outside = 0.0;
    // Each half is one straight piece from its end's height to 0 at the centre, so one
    // sign: its integral over the part of [0, 1] it covers is a trapezoid.
    for (from, to, h) in [(x0, centre, start.height()), (centre, x1, end.height())] {
        let a = from.max(0.0);
        let b = to.min(1.0);
        if b <= a || h == 0.0 {
            continue;
        }
        let at = |x: f64| {
            let far = if from == x0 { centre - x } else { x - centre };
            h * far / (to - from)
        };
        let s = 0.5 * (at(a) + at(b)) * (b - a);
        if s > 0.0 {
            inside += s;
        } else {
            outside -= s;
        }
    }
    (inside, outside)
}

/// The area texture, `AREA_SIZE²` texels of RG8 (row-major, two bytes a texel):
/// texel `(start_code * D + before, end_code * D + after)` holds [`area`] × 255.
pub fn area_texture() -> Vec<u8> {
    let n = AREA_SIZE as usize;
    let d = AREA_DISTANCES;
    let mut texels = vec![0u8; n * n * 2];
    for y in 0..AREA_SIZE {
        for x in 0..AREA_SIZE {
            let (Some(start), Some(end)) = (Crossing::from_code(x / d), Crossing::from_code(y / d))
            else {
                continue;
            };
            let (inside, outside) = area(x % d, y % d, start, end);
            let i = (y as usize * n + x as usize) * 2;
            texels[i] = (inside * 255.0).round() as u8;
            texels[i + 1] = (outside * 255.0).round() as u8;
        }
    }
    texels
}

/// Where a run ends inside the last pair of pixels its search fetched, relative to the
/// pair's pixel nearer the run (`near`; `far` is the next one outwards), from the pair's
/// edge flags: -1 (the run ended before `near`), 0 (at `near`), 1 (at `far`, or runs on
/// past it). `own` are the run's edges, `cross` the perpendicular ones (in either row
/// of the edge), each `[near, far]`. Searching
/// backwards (left or up) a pixel's crossing edge lies between it and the next pixel
/// outwards; searching forwards, between it and the previous one.
pub fn search_offset(forwards: bool, own: [bool; 2], cross: [bool; 2]) -> i32 {
    let ([own_near, own_far], [cross_near, cross_far]) = (own, cross);
    if forwards {
        if cross_near || !own_near {
            -1
        } else if cross_far || !own_far {
            0
        } else {
            1
        }
    } else if !own_near {
        -1
    } else if cross_near || !own_far {
        0
    } else {
        1
    }
}

/// The search texture, `SEARCH_SIZE²` texels of RG8: at ([`search_code`] of the run's
/// own edges, that of the crossing edges) of a fetch, [`search_offset`] + 1 backwards (r)
/// and forwards (g). The run's own edges count in its row only; a crossing edge in
/// either row ends it. Codes no fetch produces hold 0.
pub fn search_texture() -> Vec<u8> {
    let n = SEARCH_SIZE as usize;
    let mut texels = vec![0u8; n * n * 2];
    let flags = |i: u32| [i & 8 != 0, i & 4 != 0, i & 2 != 0, i & 1 != 0];
    for own in (0..16).map(flags) {
        for cross in (0..16).map(flags) {
            let x = search_code(own[0], own[1], own[2], own[3]) as usize;
            let y = search_code(cross[0], cross[1], cross[2], cross[3]) as usize;
            let own = [own[0], own[1]];
            let cross = [cross[0] || cross[2], cross[1] || cross[3]];
            let i = (y * n + x) * 2;
            texels[i] = (search_offset(false, own, cross) + 1) as u8;
            texels[i + 1] = (search_offset(true, own, cross) + 1) as u8;
        }
    }
    texels
}
