// The selected-subcommand slot shared by apps/cmd_*.cpp and main().
#include "apps/commands.h"

#include <CLI/CLI.hpp>

namespace msol::apps {
namespace {
std::function<int()>& selected() {
  static std::function<int()> fn;
  return fn;
}
}  // namespace

void select_command(std::function<int()> fn) { selected() = std::move(fn); }

int run_selected(CLI::App& app) {
  if (!selected()) {
    std::puts(app.help().c_str());
    return 2;
  }
  return selected()();
}

}  // namespace msol::apps
