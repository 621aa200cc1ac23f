// The process heap over a long run. A stream that runs for hours allocates
// and frees the same sizes millions of times (Mesa llvmpipe alone makes tens
// of thousands of short-lived allocations a frame); glibc keeps freed pages
// resident inside its per-thread arenas and opens new arenas as threads
// contend, so resident memory creeps up while the live heap stays flat. Both
// calls are no-ops on other C libraries.
#pragma once

namespace facestream {

/// Caps the number of malloc arenas at `arenas` (≥ 1) unless the user chose
/// one with MALLOC_ARENA_MAX, which wins. Call at process start, before any
/// thread allocates: arenas already made stay. glibc's default is 8 per core.
void limit_heap_arenas(int arenas);

/// Returns the heap's free pages to the system (glibc malloc_trim(0): every
/// arena, not just the top of the main heap), so resident memory follows the
/// live heap. Takes each arena's lock in turn: call it seldom (the streaming
/// graph does every heap_trim_interval_s), never per frame.
void return_free_heap_pages();

}  // namespace facestream
