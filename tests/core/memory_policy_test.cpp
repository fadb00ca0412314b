// KeepFreedMemoryForReuse: accepted by the C library where it is supported.
#include "core/memory_policy.h"

#include <cstdlib>

#include <gtest/gtest.h>

namespace drapelab {
namespace {

TEST(MemoryPolicy, GlibcAcceptsBothSettings) {
  unsetenv("DRAPELAB_KEEP_FREED_MEMORY");
#if defined(__GLIBC__)
  EXPECT_TRUE(KeepFreedMemoryForReuse());
#else
  EXPECT_FALSE(KeepFreedMemoryForReuse()) << "a no-op off glibc";
#endif
}

TEST(MemoryPolicy, SwitchedOffByTheEnvironment) {
  setenv("DRAPELAB_KEEP_FREED_MEMORY", "0", 1);
  EXPECT_FALSE(KeepFreedMemoryForReuse());
  unsetenv("DRAPELAB_KEEP_FREED_MEMORY");
}

}  // namespace
}  // namespace drapelab
