// Light lists of 16-bit indices, two to a 32-bit word, sized by demand each frame: the
// culling runs twice. Its counting dispatch (LIST_COUNT) adds each list's entries to
// its head; `lighting/list_offsets.wgsl` turns the counts into offsets in one shared
// pool (each list's start even, so a word never holds two lists); the filling dispatch
// appends the entries at those offsets. A head is (count, first entry); entry k of a
// list is in word (first + k) / 2, low half for even k. The shading loop reads one
// word for two lights, half the loads of one index per word. The culling writes
// them through `common/list_writer.wgsl`.
//
// The pool is cleared before the culling, so a write is one `atomicOr` (two writers
// share a word). A list the pool cannot hold, or one that would hold a light index
// above 0xffff (`list_entry_fits`), is marked overflowing (LIST_OVERFLOW in its count)
// and its pixels light with every light; the pool grows from the counts the frame
// measured, so that happens only until the next frames catch up.
const LIST_INDEX_MAX: u32 = 0xffffu;
// Set in a list's count when it overflows.
const LIST_OVERFLOW: u32 = 0x80000000u;

fn list_entry_fits(i: u32) -> bool {
    return i <= LIST_INDEX_MAX;
}

// Uniform light windows: frames with more lights than one uniform table holds (and at
// most LIGHT_WINDOWS_MAX tables' worth) split each list by window, light i in window
// i / LIGHT_WINDOW, so that the shading reads each window's lights from its own
// uniform binding (SIMD drivers gather uniform elements several times faster than they
// load storage ones: `common/list_shade.wgsl`). List `list`'s part for window w is
// list `list * windows + w`.
const LIGHT_WINDOW: u32 = 1024u;
const LIGHT_WINDOWS_MAX: u32 = 8u;

// Windows of a frame with `lights` lights: 1 when one table holds them all or too many
// tables would be needed (the shading then reads the storage buffer).
fn light_windows(lights: u32) -> u32 {
    return select(1u, (lights + LIGHT_WINDOW - 1u) / LIGHT_WINDOW, lights > LIGHT_WINDOW && lights <= LIGHT_WINDOW * LIGHT_WINDOWS_MAX);
}

// Shadow windows (SHADOW_WINDOWS frames, `passes::shadows::ShadowPlan::uniform_table`):
// `split` (view flags y) holds the first light of shadow windows 1 and 2, 16 bits each
// (0: unused). Window w's lights are those from its first light to the next window's,
// and each list is split by shadow window as by light window above, so that the
// shading reads each part's shadow maps from one uniform binding.
fn shadow_window_start(w: u32, split: u32) -> u32 {
    return select(select(split >> 16u, split & 0xffffu, w == 1u), 0u, w == 0u);
}

fn shadow_window_of(i: u32, split: u32) -> u32 {
    let b1 = split & 0xffffu;
    let b2 = split >> 16u;
    return select(0u, 1u, b1 != 0u && i >= b1) + select(0u, 1u, b2 != 0u && i >= b2);
}

// Parts of each list: its light windows, or (frames within one light window) its
// shadow windows.
fn list_parts(lights: u32, split: u32) -> u32 {
    let shadow = 1u + select(0u, 1u, (split & 0xffffu) != 0u) + select(0u, 1u, (split >> 16u) != 0u);
    return select(shadow, light_windows(lights), lights > LIGHT_WINDOW);
}

// The part of list `list` that holds light `i` (`lights`, `split`: the view's light
// count and flags y).
fn sub_list(list: u32, i: u32, lights: u32, split: u32) -> u32 {
    let parts = list_parts(lights, split);
    let part = select(shadow_window_of(i, split), i / LIGHT_WINDOW, lights > LIGHT_WINDOW);
    return list * parts + select(0u, part, parts > 1u);
}
