// The light lists' offsets in the pool, from the counting dispatch's per-list counts
// (see `common/packed_lists.wgsl`): one workgroup, each invocation summing a run of
// lists, a workgroup scan of the runs, then each run's offsets. A list that does not
// fit the pool (or holds an index too large) is marked overflowing; the others' counts
// are reset to 0 for the filling dispatch to count up again. `list_stats` gets what
// the frame needed: [entries (the lists' sizes rounded to even, in all), overflowing
// lists, longest list, pool capacity in entries].
#include "common/packed_lists.wgsl"

@group(1) @binding(2) var<storage, read_write> list_heads: array<u32>;
@group(1) @binding(3) var<storage, read_write> list_words: array<u32>;
@group(1) @binding(6) var<storage, read_write> list_stats: array<atomic<u32>>;

const SCAN: u32 = 256u;
var<workgroup> sums: array<u32, SCAN>;

@compute @workgroup_size(256)
fn cs(@builtin(local_invocation_index) li: u32) {
    let lists = arrayLength(&list_heads) / 2u;
    let capacity = arrayLength(&list_words) * 2u;
    let run = (lists + SCAN - 1u) / SCAN;
    let first = min(li * run, lists);
    let last = min(first + run, lists);
    var sum = 0u;
    for (var t = first; t < last; t++) {
        let c = list_heads[2u * t];
        sum += select((c + 1u) & ~1u, 0u, c >= LIST_OVERFLOW);
    }
    sums[li] = sum;
    workgroupBarrier();
    // Inclusive scan (Hillis–Steele): log2(256) = 8 steps.
    for (var d = 1u; d < SCAN; d *= 2u) {
        var v = 0u;
        if li >= d {
            v = sums[li - d];
        }
        workgroupBarrier();
        sums[li] += v;
        workgroupBarrier();
    }
    var offset = sums[li] - sum;
    var overflowing = 0u;
    var longest = 0u;
    for (var t = first; t < last; t++) {
        let c = list_heads[2u * t];
        let size = (c + 1u) & ~1u;
        let fits = c < LIST_OVERFLOW && offset + size <= capacity;
        list_heads[2u * t] = select(LIST_OVERFLOW, 0u, fits);
        list_heads[2u * t + 1u] = offset;
        offset += select(0u, size, c < LIST_OVERFLOW);
        overflowing += select(1u, 0u, fits);
        longest = max(longest, c & ~LIST_OVERFLOW);
    }
    atomicAdd(&list_stats[1], overflowing);
    atomicMax(&list_stats[2], longest);
    if li == SCAN - 1u {
        atomicStore(&list_stats[0], sums[SCAN - 1u]);
        atomicStore(&list_stats[3], capacity);
    }
}
