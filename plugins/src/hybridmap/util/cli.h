// Command-line parsing shared by the tools in plugins/tools/.
//
// Long options only: `--name value` or `--name=value`; list options take all
// following values up to the next `--option` (or may be repeated). Each option
// binds to a field of a stage's options struct, so the struct's in-class
// default is the CLI default. An option bound to a config key is named by the
// key (`AddConfig("vocabulary.size", ...)` is `--vocabulary.size`, as COLMAP's
// option manager spells `--SiftExtraction.max_image_size`); files and other
// CLI-only options keep plain names (`Add("output", ...)` is `--output`).
// `--print-defaults` prints the config-bound options' defaults as YAML blocks
// mirroring config.schema.yaml, the one machine-readable list of the keys a
// binary takes:
//
//   vocabulary:
//     size: 6000
//
// `--help` prints usage for humans. Both exit 0 without running the stage.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hybridmap {

class ArgParser {
 public:
  ArgParser(std::string program, std::string summary);

  // CLI-only option `--name`.
  void Add(const std::string& name, std::string* value, const std::string& help,
           bool required = false);
  void Add(const std::string& name, int* value, const std::string& help);
  void Add(const std::string& name, int64_t* value, const std::string& help);
  void Add(const std::string& name, uint64_t* value, const std::string& help);
  void Add(const std::string& name, double* value, const std::string& help);
  // Flag: `--name` sets true; `--name=false` / `--name=true` also accepted.
  void Add(const std::string& name, bool* value, const std::string& help);
  // List: `--name a b c` and/or `--name a --name b`.
  void Add(const std::string& name, std::vector<std::string>* values, const std::string& help,
           bool required = false);

  // Config-bound option `--block.key` for the config key "block.key"; listed by
  // --print-defaults. T is one of the scalar types of Add.
  template <typename T>
  void AddConfig(const std::string& key, T* value, const std::string& help) {
    CheckKey(key);
    Add(key, value, help);
    entries_.back().is_config = true;
  }

  // Parses argv. Returns false if --help or --print-defaults was handled
  // (printed to stdout). Throws std::invalid_argument on unknown options,
  // missing values, malformed numbers and missing required options.
  bool Parse(int argc, const char* const* argv);

  std::string Help() const;
  std::string Defaults() const;

 private:
  struct Entry {
    std::string name;
    std::string help;
    std::string default_text;
    bool required = false;
    bool is_flag = false;
    bool is_list = false;
    bool is_config = false;
    bool seen = false;
    std::function<void(const std::string&)> set;
  };
  static Entry MakeEntry(const std::string& name, const std::string& help,
                         const std::string& default_text, bool required = false);
  static void CheckKey(const std::string& key);
  void AddEntry(Entry entry);

  std::string program_;
  std::string summary_;
  std::vector<Entry> entries_;
};

// Runs a tool body and turns exceptions into a message on stderr and an exit
// code: 0 success, 2 usage error or invalid option (std::invalid_argument),
// 1 any other error (bad input, failed output, ...).
int RunTool(const std::string& program, const std::function<void()>& body);

// The non-empty items of a comma-separated flag value ("a,,b" -> {a, b}).
std::vector<std::string> SplitCommaList(const std::string& text);

}  // namespace hybridmap
