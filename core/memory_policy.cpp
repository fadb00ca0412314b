#include "core/memory_policy.h"

#include <cstdlib>  // defines __GLIBC__ on glibc
#include <string>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace drapelab {

bool KeepFreedMemoryForReuse() {
  // DRAPELAB_KEEP_FREED_MEMORY=0 keeps the C library's defaults (to measure the difference).
  const char* env = std::getenv("DRAPELAB_KEEP_FREED_MEMORY");
  if (env && std::string(env) == "0") return false;
#if defined(__GLIBC__)
  // 32 MiB is glibc's largest allowed mmap threshold on 64-bit systems.
  const bool mmap_ok = mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1;
  const bool trim_ok = mallopt(M_TRIM_THRESHOLD, 256 << 20) == 1;
  return mmap_ok && trim_ok;
#else
  return false;
#endif
}

}  // namespace drapelab
