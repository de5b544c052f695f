#include "hybridmap/util/progress.h"

#include <cstdio>
#include <memory>

namespace hybridmap {

Progress StderrProgress(const std::string& program) {
  auto timer = std::make_shared<Timer>();
  return [program, timer](const std::string& message) {
    std::fprintf(stderr, "[%s %7.1fs] %s\n", program.c_str(), timer->Seconds(), message.c_str());
    std::fflush(stderr);
  };
}

}  // namespace hybridmap
