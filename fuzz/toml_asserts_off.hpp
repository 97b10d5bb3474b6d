// Force-included (-include) into the fuzz targets' copy of core/config.cpp: toml++'s debug-only
// precondition asserts become no-ops, as in Debian's NDEBUG build of the library, without NDEBUG's
// __builtin_assume (fuzz/CMakeLists.txt says why; docs/reliability.md lists the finding).
#pragma once
#define TOML_ASSERT(expr) static_cast<void>(0)
