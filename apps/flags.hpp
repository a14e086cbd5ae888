#pragma once
// A small command-line flag parser for the dangermap subcommands: every flag is declared
// with its help text, so `--help` documents all of them and unknown flags are errors.

#include <functional>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "dangermap/error.hpp"

namespace dangermap::apps {

class Flags {
 public:
  Flags(std::string command, std::string summary)
      : command_(std::move(command)), summary_(std::move(summary)) {}

  /// A flag taking one value.
  void option(const std::string& name, const std::string& value_name, const std::string& help,
              std::function<void(const std::string&)> set) {
    specs_.push_back({name, value_name, help, std::move(set), {}, {}});
  }
  /// A flag taking every following argument up to the next flag.
  void list(const std::string& name, const std::string& value_name, const std::string& help,
            std::function<void(const std::string&)> add) {
    specs_.push_back({name, value_name + "...", help, {}, std::move(add), {}});
  }
  /// A switch.
  void toggle(const std::string& name, const std::string& help, std::function<void()> on) {
    specs_.push_back({name, "", help, {}, {}, std::move(on)});
  }

  /// Parses argv[first..]; returns false when --help was given (after printing help).
  bool parse(int argc, char** argv, int first) {
    for (int i = first; i < argc; ++i) {
      const std::string arg = argv[i];
      if (arg == "--help" || arg == "-h") {
        printHelp(std::cout);
        return false;
      }
      const Spec* spec = find(arg);
      if (!spec) throw makeError("unknown flag '", arg, "' for '", command_, "' (see --help)");
      try {
        if (spec->on) {
          spec->on();
        } else if (spec->add) {
          int n = 0;
          while (i + 1 < argc && std::string(argv[i + 1]).rfind("--", 0) != 0) {
            spec->add(argv[++i]);
            ++n;
          }
          if (n == 0) throw makeError("flag ", arg, " needs at least one value");
        } else {
          if (i + 1 >= argc) throw makeError("flag ", arg, " needs a value");
          spec->set(argv[++i]);
        }
      } catch (const std::invalid_argument&) {
        throw makeError("flag ", arg, ": '", argv[i], "' is not a number");
      } catch (const std::out_of_range&) {
        throw makeError("flag ", arg, ": '", argv[i], "' is out of range");
      }
    }
    return true;
  }

  void printHelp(std::ostream& os) const {
    os << "usage: dangermap " << command_ << " [flags]\n\n" << summary_ << "\n\nflags:\n";
    for (const auto& s : specs_) {
      std::string left = "  " + s.name + (s.value_name.empty() ? "" : " " + s.value_name);
      if (left.size() < 30) left.resize(30, ' ');
      os << left << " " << s.help << "\n";
    }
    os << "  --help                       this text\n";
  }

 private:
  struct Spec {
    std::string name, value_name, help;
    std::function<void(const std::string&)> set, add;
    std::function<void()> on;
  };
  const Spec* find(const std::string& name) const {
    for (const auto& s : specs_) {
      if (s.name == name) return &s;
    }
    return nullptr;
  }
  std::string command_, summary_;
  std::vector<Spec> specs_;
};

}  // namespace dangermap::apps
