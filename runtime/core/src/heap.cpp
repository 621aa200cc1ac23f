#include "facestream/core/heap.h"

#include <cstdlib>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "facestream/core/error.h"

namespace facestream {

void limit_heap_arenas(int arenas) {
  if (arenas < 1) precondition_failed("limit_heap_arenas: arenas must be >= 1, got {}", arenas);
#if defined(__GLIBC__)
  const char* chosen = std::getenv("MALLOC_ARENA_MAX");
  if (chosen == nullptr || *chosen == '\0') mallopt(M_ARENA_MAX, arenas);
#endif
}

void return_free_heap_pages() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

}  // namespace facestream
