#include "hybridmap/util/cli.h"

#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>

namespace hybridmap {
namespace {

int64_t ParseInt(const std::string& name, const std::string& text) {
  try {
    size_t used = 0;
    const long long v = std::stoll(text, &used);
    if (used == text.size()) return v;
  } catch (const std::exception&) {
  }
  throw std::invalid_argument("option --" + name + ": '" + text + "' is not an integer");
}

double ParseDouble(const std::string& name, const std::string& text) {
  try {
    size_t used = 0;
    const double v = std::stod(text, &used);
    if (used == text.size()) return v;
  } catch (const std::exception&) {
  }
  throw std::invalid_argument("option --" + name + ": '" + text + "' is not a number");
}

std::string FormatDouble(double v) {
  // Shortest representation that reads back as the same double, in fixed
  // notation where that is exact: YAML 1.1 reads "2e+02" as a string.
  const auto shortest = [v](bool fixed) {
    std::string out;
    for (int precision = fixed ? 0 : 1; precision <= 17; ++precision) {
      std::ostringstream s;
      if (fixed) s << std::fixed;
      s.precision(precision);
      s << v;
      out = s.str();
      if (std::stod(out) == v) break;
    }
    return out;
  };
  std::string out = shortest(false);
  if (out.find('e') != std::string::npos && std::abs(v) >= 1e-4 && std::abs(v) < 1e15) {
    out = shortest(true);
  }
  if (out.find_first_of(".eEn") == std::string::npos) out += ".0";
  return out;
}

}  // namespace

ArgParser::Entry ArgParser::MakeEntry(const std::string& name, const std::string& help,
                                      const std::string& default_text, bool required) {
  Entry e;
  e.name = name;
  e.help = help;
  e.default_text = default_text;
  e.required = required;
  return e;
}

ArgParser::ArgParser(std::string program, std::string summary)
    : program_(std::move(program)), summary_(std::move(summary)) {}

void ArgParser::CheckKey(const std::string& key) {
  const size_t dot = key.find('.');
  if (dot == std::string::npos || dot == 0 || dot + 1 == key.size() ||
      key.find('.', dot + 1) != std::string::npos) {
    throw std::invalid_argument("ArgParser: config key '" + key + "' is not block.key");
  }
}

void ArgParser::AddEntry(Entry entry) {
  for (const Entry& e : entries_) {
    if (e.name == entry.name) {
      throw std::invalid_argument("ArgParser: option --" + entry.name + " added twice");
    }
  }
  entries_.push_back(std::move(entry));
}

void ArgParser::Add(const std::string& name, std::string* value, const std::string& help,
                    bool required) {
  Entry e = MakeEntry(name, help, *value, required);
  e.set = [value](const std::string& v) { *value = v; };
  AddEntry(std::move(e));
}

void ArgParser::Add(const std::string& name, int* value, const std::string& help) {
  Entry e = MakeEntry(name, help, std::to_string(*value));
  e.set = [value, name](const std::string& v) {
    const int64_t parsed = ParseInt(name, v);
    if (parsed < INT32_MIN || parsed > INT32_MAX) {
      throw std::invalid_argument("option --" + name + ": " + v + " is out of range");
    }
    *value = static_cast<int>(parsed);
  };
  AddEntry(std::move(e));
}

void ArgParser::Add(const std::string& name, int64_t* value, const std::string& help) {
  Entry e = MakeEntry(name, help, std::to_string(*value));
  e.set = [value, name](const std::string& v) { *value = ParseInt(name, v); };
  AddEntry(std::move(e));
}

void ArgParser::Add(const std::string& name, uint64_t* value, const std::string& help) {
  Entry e = MakeEntry(name, help, std::to_string(*value));
  e.set = [value, name](const std::string& v) {
    const int64_t parsed = ParseInt(name, v);
    if (parsed < 0) throw std::invalid_argument("option --" + name + ": must be >= 0");
    *value = static_cast<uint64_t>(parsed);
  };
  AddEntry(std::move(e));
}

void ArgParser::Add(const std::string& name, double* value, const std::string& help) {
  Entry e = MakeEntry(name, help, FormatDouble(*value));
  e.set = [value, name](const std::string& v) { *value = ParseDouble(name, v); };
  AddEntry(std::move(e));
}

void ArgParser::Add(const std::string& name, bool* value, const std::string& help) {
  Entry e = MakeEntry(name, help, *value ? "true" : "false");
  e.is_flag = true;
  e.set = [value, name](const std::string& v) {
    if (v == "true" || v == "1") {
      *value = true;
    } else if (v == "false" || v == "0") {
      *value = false;
    } else {
      throw std::invalid_argument("option --" + name + ": '" + v + "' is not true/false");
    }
  };
  AddEntry(std::move(e));
}

void ArgParser::Add(const std::string& name, std::vector<std::string>* values,
                    const std::string& help, bool required) {
  Entry e = MakeEntry(name, help, "", required);
  e.is_list = true;
  e.set = [values](const std::string& v) { values->push_back(v); };
  AddEntry(std::move(e));
}

bool ArgParser::Parse(int argc, const char* const* argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << Help();
      return false;
    }
    if (arg == "--print-defaults") {
      std::cout << Defaults();
      return false;
    }
  }
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("--", 0) != 0 || arg.size() == 2) {
      throw std::invalid_argument("unexpected argument '" + arg + "' (see --help)");
    }
    std::string name = arg.substr(2);
    std::string inline_value;
    bool has_inline = false;
    const size_t eq = name.find('=');
    if (eq != std::string::npos) {
      inline_value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_inline = true;
    }
    Entry* entry = nullptr;
    for (Entry& e : entries_) {
      if (e.name == name) entry = &e;
    }
    if (entry == nullptr) {
      throw std::invalid_argument("unknown option '--" + name + "' (see --help)");
    }
    if (entry->seen && !entry->is_list) {
      throw std::invalid_argument("option --" + name + " given twice");
    }
    entry->seen = true;
    if (has_inline) {
      entry->set(inline_value);
    } else if (entry->is_flag) {
      entry->set("true");
    } else if (entry->is_list) {
      int consumed = 0;
      while (i + 1 < argc && std::string(argv[i + 1]).rfind("--", 0) != 0) {
        entry->set(argv[++i]);
        ++consumed;
      }
      if (consumed == 0) throw std::invalid_argument("option --" + name + " needs a value");
    } else {
      if (i + 1 >= argc) throw std::invalid_argument("option --" + name + " needs a value");
      entry->set(argv[++i]);
    }
  }
  for (const Entry& e : entries_) {
    if (e.required && !e.seen) {
      throw std::invalid_argument("missing required option --" + e.name + " (see --help)");
    }
  }
  return true;
}

std::string ArgParser::Help() const {
  std::ostringstream s;
  s << "Usage: " << program_ << " [options]\n\n" << summary_ << "\n\nOptions:\n";
  for (const Entry& e : entries_) {
    std::string flag = "  --" + e.name;
    if (e.is_list) {
      flag += " FILE...";
    } else if (!e.is_flag) {
      flag += " VALUE";
    }
    s << flag << "\n      " << e.help;
    if (e.required) {
      s << " (required)";
    } else if (!e.is_list) {
      s << " [default: " << (e.default_text.empty() ? "\"\"" : e.default_text) << "]";
    }
    if (e.is_config) s << " (config key)";
    s << "\n";
  }
  s << "  --print-defaults\n      Print the config defaults of the options above as YAML "
       "and exit.\n  --help\n      Print this help and exit.\n";
  return s.str();
}

std::string ArgParser::Defaults() const {
  // Blocks in order of first appearance.
  std::vector<std::string> blocks;
  std::map<std::string, std::vector<const Entry*>> by_block;
  for (const Entry& e : entries_) {
    if (!e.is_config) continue;
    const std::string block = e.name.substr(0, e.name.find('.'));
    if (by_block.find(block) == by_block.end()) blocks.push_back(block);
    by_block[block].push_back(&e);
  }
  std::ostringstream s;
  for (const std::string& block : blocks) {
    s << block << ":\n";
    for (const Entry* e : by_block[block]) {
      s << "  " << e->name.substr(block.size() + 1) << ": " << e->default_text << "\n";
    }
  }
  return s.str();
}

int RunTool(const std::string& program, const std::function<void()>& body) {
  try {
    body();
    return 0;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "%s: error: %s\n", program.c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", program.c_str(), e.what());
    return 1;
  }
}

std::vector<std::string> SplitCommaList(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

}  // namespace hybridmap
