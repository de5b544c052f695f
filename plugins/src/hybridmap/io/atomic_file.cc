#include "hybridmap/io/atomic_file.h"

#include <unistd.h>

#include <filesystem>
#include <system_error>

#include "hybridmap/util/errors.h"

namespace hybridmap {

AtomicOutput::AtomicOutput(const std::string& path) : path_(path) {
  if (path.empty()) throw std::invalid_argument("output path is empty");
  namespace fs = std::filesystem;
  const fs::path p(path);
  temp_path_ = path + ".tmp." + std::to_string(static_cast<long>(::getpid()));
  if (p.has_parent_path()) {
    std::error_code ec;
    fs::create_directories(p.parent_path(), ec);
    if (ec) {
      throw OutputError("cannot create folder '" + p.parent_path().string() + "' for '" + path +
                        "': " + ec.message());
    }
  }
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) {
    std::error_code ec;
    std::filesystem::remove(temp_path_, ec);
  }
}

void AtomicOutput::Commit() {
  std::error_code ec;
  std::filesystem::rename(temp_path_, path_, ec);
  if (ec) {
    throw OutputError("cannot rename '" + temp_path_ + "' to '" + path_ + "': " + ec.message());
  }
  committed_ = true;
}

void CopyFileAtomically(const std::string& from, const std::string& to) {
  AtomicOutput out(to);
  std::error_code ec;
  std::filesystem::copy_file(from, out.temp_path(),
                             std::filesystem::copy_options::overwrite_existing, ec);
  if (ec) throw OutputError("cannot copy '" + from + "' to '" + to + "': " + ec.message());
  out.Commit();
}

}  // namespace hybridmap
