#pragma once
// How the drapelab executables ask the C library to manage freed memory.

namespace drapelab {

/// Keeps freed memory in the process for reuse instead of handing it back to the system between
/// stages: on glibc, blocks up to 32 MiB come from the heap (M_MMAP_THRESHOLD) and up to
/// 256 MiB of free heap top is kept (M_TRIM_THRESHOLD); elsewhere a no-op. The pipeline frees and
/// re-allocates image-sized buffers (3–6 MB for a 1024×768 float image) many times per stage;
/// with glibc's defaults each comes back as fresh pages from the system, and every first touch of
/// a page is a page fault (measured on a 2-core VM: a stereo `MeasureCapture` of the benchmark
/// frame 211 → 166 ms, page faults 54k → 20k; the same filters 4–11× slower than in a loop that
/// reuses its buffers). Peak memory is unchanged; the process just does not shrink after a peak.
/// Called first thing by the `drapelab` CLI and the benchmarks; a program embedding the
/// libraries decides for itself. With the environment variable DRAPELAB_KEEP_FREED_MEMORY=0 it
/// leaves the defaults (to measure the difference). Returns false where the setting was refused,
/// is unsupported or was switched off.
bool KeepFreedMemoryForReuse();

}  // namespace drapelab
