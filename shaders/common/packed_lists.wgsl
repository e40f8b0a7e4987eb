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

// The part of list `list` that holds light `i`.
fn sub_list(list: u32, i: u32, windows: u32) -> u32 {
    return list * windows + select(0u, i / LIGHT_WINDOW, windows > 1u);
}
