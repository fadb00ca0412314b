// Linked into every benchmark: the memory policy of the drapelab CLI (core/memory_policy.h),
// set before main, so that the benchmarks time what the CLI runs.
#include "core/memory_policy.h"

namespace {
const bool kKeepFreedMemory = drapelab::KeepFreedMemoryForReuse();
}  // namespace
