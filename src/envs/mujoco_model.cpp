// Finding and compiling the MJCF models (mujoco_model.h).
#include "envs/mujoco_model.h"

#include <fmt/format.h>
#include <mujoco/mujoco.h>

#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <vector>

namespace msol::envs {
namespace fs = std::filesystem;

std::string find_asset(const std::string& file) {
  if (const char* dir = std::getenv("MSOL_ASSETS_DIR"); dir != nullptr && *dir != '\0') {
    // An explicit directory is the answer even if the file is missing there: the load then says so.
    return (fs::path(dir) / file).string();
  }
  std::vector<fs::path> candidates;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    fs::path dir = exe.parent_path();
    for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
      candidates.push_back(dir / "assets");
      if (dir == dir.root_path()) break;
    }
  }
  candidates.push_back(fs::current_path(ec) / "assets");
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
