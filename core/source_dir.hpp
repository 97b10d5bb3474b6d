// Where the source tree of this build is: the plot scripts (bench/, roofline/, sim/), the fuzz
// corpus and the committed perf-gate baseline live there. Defined in one generated file
// (build/generated/source_dir.cpp) rather than as a compile definition on every target, so that
// two checkouts compile identical objects (ccache shares them) and only one file changes.
#pragma once

namespace fewha {

const char* source_dir();

}  // namespace fewha
