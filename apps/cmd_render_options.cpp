// `msol render-options RUN [--task T] [--phase train|transfer] [--out DIR]`: draws what each option of a trained
// run does per cell (paper Fig. 3) as data (CSV, JSON) and a picture (PNG, SVG).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <fmt/format.h>

#include "apps/commands.h"
#include "inspect/option_maps.h"

namespace msol::apps {
namespace fs = std::filesystem;
namespace {

struct RenderArgs {
  std::string run;
  int task = -1;
  std::string phase = "train";
  std::string out;
};

int run_render(const RenderArgs& args) {
  train::OptionMapRequest req{args.run, args.phase, args.task};
  const train::OptionMaps maps = train::option_maps(req);
  const std::string out = args.out.empty() ? (fs::path(args.run) / "option-maps").string() : args.out;
  train::write_option_maps(maps, out);
  fs::path script = fs::path(MSOL_SOURCE_DIR) / "scripts" / "plot_option_maps.py";
  const std::string cmd = fmt::format("/usr/bin/python3 '{}' '{}'", script.string(), out);
  if (std::system(cmd.c_str()) != 0) {
    std::fprintf(stderr, "msol: render-options wrote the data to %s but could not draw it (needs python3-matplotlib: "
                         "apt-get install python3-matplotlib)\n", out.c_str());
    return 1;
  }
  std::printf("%s of %s: %s/option-maps.png and .svg\n", maps.policy.c_str(), args.run.c_str(), out.c_str());
  return 0;
}

}  // namespace

void register_render_options(CLI::App& app) {
  auto* sub = app.add_subcommand("render-options", "Draw each option of a trained run per cell: most likely action and "
                                                   "termination probability (paper Fig. 3)");
  auto args = std::make_shared<RenderArgs>();
  sub->add_option("run", args->run, "Run directory")->required();
  sub->add_option("--task", args->task, "Draw this task's posteriors (index; default: the shared priors)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--phase", args->phase, "train: the trained options; transfer: the transfer phase's networks")
      ->check(CLI::IsMember({"train", "transfer"}));
  sub->add_option("--out", args->out, "Output folder (default RUN/option-maps)");
  sub->callback([args] { select_command([args] { return run_render(*args); }); });
}

}  // namespace msol::apps
