// Shared body of the fuzz targets: each target hands the fuzzer's bytes, as a
// file, to one native reader. A reader may refuse the file (InputError naming
// the file and the cause); anything else -- a crash, a sanitizer report, a
// hang, another exception escaping -- is a finding.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

#include "hybridmap/util/errors.h"

namespace hybridmap::fuzz {

// A per-process scratch file (in /dev/shm when there is one) holding `data`.
inline const std::string& WriteInput(const uint8_t* data, size_t size) {
  static const std::string path = [] {
    const char* dir =
        access("/dev/shm", W_OK) == 0 ? "/dev/shm" : (getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp");
    return std::string(dir) + "/hybridmap-fuzz-" + std::to_string(static_cast<long>(getpid())) +
           ".h5";
  }();
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  return path;
}

template <typename Reader>
int RunReader(const uint8_t* data, size_t size, Reader read) {
  const std::string& path = WriteInput(data, size);
  try {
    read(path);
  } catch (const InputError&) {
    // Refused with a message: the expected outcome for a bad file.
  }
  return 0;
}

}  // namespace hybridmap::fuzz

// One target per file: HYBRIDMAP_FUZZ_TARGET(ReadX(path)).
#define HYBRIDMAP_FUZZ_TARGET(call)                                                               \
  extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {                       \
    return hybridmap::fuzz::RunReader(data, size, [](const std::string& path) { (void)(call); }); \
  }
