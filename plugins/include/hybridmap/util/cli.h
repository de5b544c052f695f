// Command-line parsing shared by the tools in plugins/tools/.
//
// Long options only: `--name value` or `--name=value`; list options take all
// following values up to the next `--option` (or may be repeated). Each option
// binds to a field of a stage's options struct, so the struct's in-class
// default is the CLI default. An option may carry a config key
// ("vocabulary.size"): `--print-defaults` prints those options' defaults as
// YAML blocks mirroring config.schema.yaml:
//
//   vocabulary:
//     size: 6000
//
// `--help` prints usage. Both exit 0 without running the stage.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace hybridmap {

class ArgParser {
 public:
  ArgParser(std::string program, std::string summary);

  // `key` is the config key ("block.field") or "" for CLI-only options.
  void Add(const std::string& name, std::string* value, const std::string& help,
           const std::string& key = "", bool required = false);
  void Add(const std::string& name, int* value, const std::string& help,
           const std::string& key = "");
  void Add(const std::string& name, int64_t* value, const std::string& help,
           const std::string& key = "");
  void Add(const std::string& name, uint64_t* value, const std::string& help,
           const std::string& key = "");
  void Add(const std::string& name, double* value, const std::string& help,
           const std::string& key = "");
  // Flag: `--name` sets true; `--name=false` / `--name=true` also accepted.
  void Add(const std::string& name, bool* value, const std::string& help,
           const std::string& key = "");
  // List: `--name a b c` and/or `--name a --name b`.
  void Add(const std::string& name, std::vector<std::string>* values,
           const std::string& help, bool required = false);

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
    std::string key;
    std::string default_text;
    bool required = false;
    bool is_flag = false;
    bool is_list = false;
    bool seen = false;
    std::function<void(const std::string&)> set;
  };
  static Entry MakeEntry(const std::string& name, const std::string& help,
                         const std::string& key, const std::string& default_text,
                         bool required = false);
  void AddEntry(Entry entry);

  std::string program_;
  std::string summary_;
  std::vector<Entry> entries_;
};

// Runs a tool body and turns exceptions into a message on stderr and an exit
// code: 0 success, 2 usage error or invalid option (std::invalid_argument),
// 1 any other error (bad input, failed output, ...).
int RunTool(const std::string& program, const std::function<void()>& body);

}  // namespace hybridmap
