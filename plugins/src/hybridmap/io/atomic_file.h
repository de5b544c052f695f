// Atomic output files: write to `<out>.tmp.<pid>` in the same folder, then
// rename over `<out>`. If the writer throws, the temporary file is removed,
// so a failed stage leaves no output (and no stale partial file) behind.
//
//   AtomicOutput out(path);
//   {
//     h5::File f = h5::File::Create(out.temp_path());
//     ... write ...
//     f.Close();
//   }
//   out.Commit();
#pragma once

#include <string>

namespace hybridmap {

class AtomicOutput {
 public:
  // Creates the parent folder of `path` if needed. Throws OutputError.
  explicit AtomicOutput(const std::string& path);
  // Removes the temporary file unless Commit() succeeded.
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }
  // Renames the temporary file to `path`. Throws OutputError.
  void Commit();

 private:
  std::string path_;
  std::string temp_path_;
  bool committed_ = false;
};

// Copies the file `from` to `to` atomically (through an AtomicOutput).
// Throws OutputError naming both files.
void CopyFileAtomically(const std::string& from, const std::string& to);

}  // namespace hybridmap
