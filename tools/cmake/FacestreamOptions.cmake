# Build flavours and warnings shared by every target.
option(FACESTREAM_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(FACESTREAM_FUZZ "Build libFuzzer targets (clang; see tools/fuzz)" OFF)
option(FACESTREAM_TSAN "Build with ThreadSanitizer (clang; see tools/tsan, which also builds an instrumented oneTBB)" OFF)
option(FACESTREAM_WERROR "Treat warnings as errors" ON)

# Compile options for project targets only (never applied to third-party code).
add_library(facestream_warnings INTERFACE)
target_compile_options(facestream_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align
  -Wno-unused-parameter
  $<$<BOOL:${FACESTREAM_WERROR}>:-Werror>)

if(FACESTREAM_FUZZ)
  # Coverage instrumentation for libFuzzer in every library, plus ASan+UBSan.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(FACESTREAM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
elseif(FACESTREAM_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

# Where facestream looks for data when neither --data nor FACESTREAM_DATA is set.
set(FACESTREAM_SOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")
