// Progress reporting for long steps. Library functions take a Progress
// callback (empty = silent); tools pass StderrProgress(), which prefixes each
// line with the program name and the elapsed time.
#pragma once

#include <chrono>
#include <functional>
#include <string>

namespace hybridmap {

using Progress = std::function<void(const std::string&)>;

// Calls progress(message) if progress is set.
inline void Report(const Progress& progress, const std::string& message) {
  if (progress) progress(message);
}

// Lines like "[train_vocabulary  12.3s] iteration 3/20 ..." on stderr.
Progress StderrProgress(const std::string& program);

// Wall-clock stopwatch.
class Timer {
 public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  void Restart() { start_ = std::chrono::steady_clock::now(); }
  double Seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace hybridmap
