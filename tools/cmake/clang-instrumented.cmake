# Initial cache (cmake -C) for the instrumented builds: tools/bootstrap
# --sanitize (ASan+UBSan), tools/tsan and tools/fuzz. Debian's clang: its
# ASan+UBSan build compiles ~1.6x faster than gcc's at the same -O1
# (measured on cmd_replay.cpp: 20 s vs 32 s); -O1 with line tables keeps
# test run times and sanitizer stack traces usable.
set(CMAKE_C_COMPILER clang CACHE STRING "")
set(CMAKE_CXX_COMPILER clang++ CACHE STRING "")
set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "")
set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O1 -gline-tables-only -DNDEBUG" CACHE STRING "")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O1 -gline-tables-only -DNDEBUG" CACHE STRING "")
