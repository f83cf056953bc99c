// Finding and compiling the MJCF models (mujoco_model.h).
#include "envs/mujoco_model.h"

#include <fmt/format.h>
#include <mujoco/mujoco.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

namespace msol::envs {
namespace fs = std::filesystem;

namespace {

std::atomic<MujocoWarningSink> g_warning_sink{nullptr};

std::string one_line(const char* message) {
  std::string m = message != nullptr ? message : "";
  for (char& c : m)
    if (c == '\n' || c == '\r') c = ' ';
  while (!m.empty() && m.back() == ' ') m.pop_back();
  return m;
}

void on_warning(const char* message) {
  if (const MujocoWarningSink sink = g_warning_sink.load()) {
    sink(message);
    return;
  }
  std::fprintf(stderr, "msol: MuJoCo warning: %s\n", one_line(message).c_str());
}

// MuJoCo's error handler must not return (MuJoCo would end the process): it throws through MuJoCo's frames, as
// MuJoCo's Python bindings do.
[[noreturn]] void on_error(const char* message) { throw std::runtime_error("MuJoCo error: " + one_line(message)); }

}  // namespace

void install_mujoco_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    mju_user_warning = on_warning;
    mju_user_error = on_error;
  });
}

MujocoWarningSink set_mujoco_warning_sink(MujocoWarningSink sink) { return g_warning_sink.exchange(sink); }

std::vector<std::string> folders_near_executable(const std::string& folder) {
  std::vector<std::string> out;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    fs::path dir = exe.parent_path();
    for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
      out.push_back((dir / folder).string());
      if (dir == dir.root_path()) break;
    }
  }
  const fs::path cwd = fs::current_path(ec);
  if (!ec) out.push_back((cwd / folder).string());
  return out;
}

std::string find_asset(const std::string& file) {
  if (const char* dir = std::getenv("MSOL_ASSETS_DIR"); dir != nullptr && *dir != '\0') {
    // An explicit directory is the answer even if the file is missing there: the load then says so.
    return (fs::path(dir) / file).string();
  }
  std::vector<fs::path> candidates;
  std::error_code ec;
  for (const std::string& d : folders_near_executable("assets")) candidates.emplace_back(d);
#ifdef MSOL_ASSETS_FALLBACK
  candidates.emplace_back(MSOL_ASSETS_FALLBACK);
#endif
  std::string looked;
  for (const fs::path& c : candidates) {
    if (fs::exists(c / file, ec)) return (c / file).string();
    looked += (looked.empty() ? "" : ", ") + c.string();
  }
  throw std::invalid_argument(
      fmt::format("cannot find the model file {} in {}; set MSOL_ASSETS_DIR to the directory holding it", file, looked));
}

MjModelPtr load_model(const std::string& path, const ModelShape& shape) {
  install_mujoco_handlers();
  char error[1000] = "";
  mjModel* raw = mj_loadXML(path.c_str(), nullptr, error, int(sizeof error));
  if (raw == nullptr) {
    std::string message = error[0] != '\0' ? error : "MuJoCo could not load it";
    for (char& c : message)
      if (c == '\n' || c == '\r') c = ' ';  // one line
    while (!message.empty() && message.back() == ' ') message.pop_back();
    throw std::invalid_argument(fmt::format("model file {}: {}", path, message));
  }
  MjModelPtr model(raw, [](const mjModel_* m) { mj_deleteModel(const_cast<mjModel*>(m)); });
  if (raw->nq != shape.nq || raw->nv != shape.nv || raw->nu != shape.nu)
    throw std::invalid_argument(fmt::format("model file {}: has nq {}, nv {}, nu {}; this family needs nq {}, nv {}, nu {}",
                                            path, raw->nq, raw->nv, raw->nu, shape.nq, shape.nv, shape.nu));
  for (int u = 0; u < raw->nu; ++u)
    if (raw->actuator_ctrllimited[u] == 0 || raw->actuator_ctrlrange[2 * u] != -1.0 ||
        raw->actuator_ctrlrange[2 * u + 1] != 1.0)
      throw std::invalid_argument(
          fmt::format("model file {}: actuator {} is not limited to ctrlrange=\"-1 1\", which the family's action "
                      "bounds are", path, u));
  return model;
}

const MjModelPtr& LazyModel::get() const {
  if (!model_) model_ = load_model(find_asset(file_), shape_);
  return model_;
}

}  // namespace msol::envs
