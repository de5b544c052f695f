// Exception types shared by the native stages.
//
// Convention (STYLE.md): programmer errors and invalid options throw
// std::invalid_argument (Check() of an options struct names the field); bad
// input data or files throw InputError whose message names the file and what
// is wrong. Tools catch both once in main (util/cli.h RunTool) and turn them
// into a message and an exit code.
#pragma once

#include <stdexcept>
#include <string>

namespace hybridmap {

// A bad input file or input data (missing dataset, wrong dtype or shape,
// NaN, truncated file, inconsistent sizes, empty scene, ...).
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Failure writing an output file.
class OutputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace hybridmap
