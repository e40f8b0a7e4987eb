// The culling's writes to the light lists (`common/packed_lists.wgsl`): counting under
// LIST_COUNT, filling otherwise. The includer declares `view`, and `list_heads` and
// `list_words`, both `array<atomic<u32>>`.
#flags LIST_COUNT
#include "common/packed_lists.wgsl"

// Light `i` into entry `entry` of the pool.
fn store_list_entry(entry: u32, i: u32) {
    atomicOr(&list_words[entry >> 1u], i << ((entry & 1u) * 16u));
}

#if LIST_COUNT
// Counting: one more entry in (its window's part of) list `whole` for light `i` (an index too large for the
// list overflows it).
fn count_list_entry(whole: u32, i: u32) {
    let list = sub_list(whole, i, light_windows(view.light_count));
    if list_entry_fits(i) {
        atomicAdd(&list_heads[2u * list], 1u);
    } else {
        atomicOr(&list_heads[2u * list], LIST_OVERFLOW);
    }
}
#else
// Filling: light `i` appended to (its window's part of) list `whole` (nothing for an overflowing list, whose
// count then stays at or above LIST_OVERFLOW).
fn append_list_entry(whole: u32, i: u32) {
    let list = sub_list(whole, i, light_windows(view.light_count));
    let slot = atomicAdd(&list_heads[2u * list], 1u);
    if slot < LIST_OVERFLOW {
        store_list_entry(atomicLoad(&list_heads[2u * list + 1u]) + slot, i);
    }
}
#endif
