// KeepFreedMemoryForReuse: accepted by the C library where it is supported.
#include "core/memory_policy.h"

#include <cstdlib>

#include <gtest/gtest.h>

namespace drapelab {
namespace {

TEST(MemoryPolicy, GlibcAcceptsBothSettings) {
#if defined(__GLIBC__)
  EXPECT_TRUE(KeepFreedMemoryForReuse());
#else
  EXPECT_FALSE(KeepFreedMemoryForReuse()) << "a no-op off glibc";
#endif
}

}  // namespace
}  // namespace drapelab
