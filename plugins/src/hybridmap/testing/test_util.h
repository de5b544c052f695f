// Helpers shared by the descriptor/vocabulary/word tests.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "hybridmap/io/hdf5.h"
#include "hybridmap/scene/synthetic_scene.h"
#include "hybridmap/util/types.h"

namespace hybridmap {
namespace testing {

// Current test as "<suite>_<name>" ('/' of parameterised names replaced).
inline std::string CurrentTestName() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name =
      std::string(info ? info->test_suite_name() : "t") + "_" + (info ? info->name() : "x");
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  return name;
}

// A fresh folder under the system temp dir, removed at the end of the test
// (or of whatever owns it).
class TempDir {
 public:
  TempDir() : TempDir("hybridmap_" + CurrentTestName() + "_" + std::to_string(::getpid())) {}
  explicit TempDir(const std::string& name) {
    path_ = std::filesystem::temp_directory_path() / name;
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string File(const std::string& name) const { return (path_ / name).string(); }
  // Number of entries in the folder (to check no temp file was left).
  int NumEntries() const {
    int n = 0;
    for (const auto& e : std::filesystem::directory_iterator(path_)) {
      (void)e;
      ++n;
    }
    return n;
  }

 private:
  std::filesystem::path path_;
};

// A path for file `name` of the current test, in a folder of this test
// process that is removed when the process exits: for helpers that make
// files deep inside a test's calls (a TempDir in the test is the first
// choice). Unique per test and process (ctest runs test cases in parallel
// processes).
inline std::string ProcessTempFile(const std::string& name) {
  static const TempDir dir("hybridmap_test_" + std::to_string(::getpid()));
  return dir.File(CurrentTestName() + "_" + name);
}

inline SyntheticSceneOptions TinySceneOptions(int64_t points = 300, int images = 12) {
  SyntheticSceneOptions o = SyntheticSceneOptions::Small(points, images);
  o.seed = 7;
  return o;
}

// Word centres in `num_clusters` tight clusters of Zipf sizes (cluster r of
// 1..num_clusters holds a share ~1/r of the words): the skew of clustered
// descriptor spaces that plain k-means turns into an unbalanced vocabulary
// tree (one child keeping the largest clusters). Cluster centres have uniform
// integer entries in [20, 235], words are a centre plus uniform integer noise
// in [-noise, noise] per entry; row i belongs to cluster cluster_of[i].
struct SkewedWords {
  FloatDescriptorMatrix words;
  std::vector<int> cluster_of;
};
inline SkewedWords MakeSkewedWords(int num_words, int num_clusters, int noise, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<double> share(num_clusters);
  double total = 0;
  for (int r = 0; r < num_clusters; ++r) total += share[r] = 1.0 / (r + 1);
  FloatDescriptorMatrix centres(num_clusters, kDescriptorDim);
  for (int r = 0; r < num_clusters; ++r)
    for (int d = 0; d < kDescriptorDim; ++d) centres(r, d) = static_cast<float>(20 + rng() % 216);
  SkewedWords out;
  out.words.resize(num_words, kDescriptorDim);
  out.cluster_of.resize(num_words);
  int row = 0;
  for (int r = 0; r < num_clusters; ++r) {
    const int end = r + 1 == num_clusters
                        ? num_words
                        : std::min(num_words, row + static_cast<int>(num_words * share[r] / total));
    for (; row < end; ++row) {
      out.cluster_of[row] = r;
      for (int d = 0; d < kDescriptorDim; ++d) {
        const int offset = static_cast<int>(rng() % (2 * noise + 1)) - noise;
        out.words(row, d) = centres(r, d) + static_cast<float>(offset);
      }
    }
  }
  return out;
}

// Rewrites one dataset of an existing file (delete + write).
template <typename T>
void ReplaceDataset(const std::string& path, const std::string& name, const h5::Shape& shape,
                    const std::vector<T>& data) {
  h5::File f = h5::File::OpenReadWrite(path);
  if (f.Exists(name)) f.Delete(name);
  f.Write<T>(name, shape, data.data());
  f.Close();
}

inline void DeleteObject(const std::string& path, const std::string& name) {
  h5::File f = h5::File::OpenReadWrite(path);
  f.Delete(name);
  f.Close();
}

inline void TruncateFile(const std::string& path, double fraction) {
  const auto size = std::filesystem::file_size(path);
  std::filesystem::resize_file(path, static_cast<uintmax_t>(size * fraction));
}

inline void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

// Expects `fn` to throw an exception of type E whose message contains all
// of `parts`.
template <typename E>
void ExpectThrowWith(const std::function<void()>& fn, const std::vector<std::string>& parts) {
  try {
    fn();
    ADD_FAILURE() << "expected an exception";
  } catch (const E& e) {
    const std::string message = e.what();
    for (const std::string& part : parts) {
      EXPECT_NE(message.find(part), std::string::npos)
          << "message '" << message << "' lacks '" << part << "'";
    }
  } catch (const std::exception& e) {
    ADD_FAILURE() << "unexpected exception type: " << e.what();
  }
}

}  // namespace testing
}  // namespace hybridmap
