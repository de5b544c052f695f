// Helpers shared by the descriptor/vocabulary/word tests.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "hybridmap/io/hdf5.h"
#include "hybridmap/scene/synthetic_scene.h"

namespace hybridmap {
namespace testing {

// A fresh folder under the system temp dir, removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string("hybridmap_") + (info ? info->test_suite_name() : "t") + "_" +
                       (info ? info->name() : "x") + "_" + std::to_string(::getpid());
    for (char& c : name) {
      if (c == '/') c = '_';
    }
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

inline SyntheticSceneOptions TinySceneOptions(int64_t points = 300, int images = 12) {
  SyntheticSceneOptions o = SyntheticSceneOptions::Small(points, images);
  o.seed = 7;
  return o;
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
