// MuJoCo models of the continuous-control families: where the project's MJCF files are (assets/) and loading one
// into a compiled model shared by every environment of a family. No MuJoCo header here: users see a pointer.
#pragma once

#include <memory>
#include <string>
#include <vector>

struct mjModel_;  // MuJoCo's compiled model (mjModel in <mujoco/mujoco.h>)

namespace msol::envs {

using MjModelPtr = std::shared_ptr<const mjModel_>;

// The project's folders as a program finds them (`assets/` here, `configs/` for `msol bench`): `folder` in the
// executable's directory and up to four levels above it, then in the current directory, in that order.
std::vector<std::string> folders_near_executable(const std::string& folder);

// The path of the model file `file` (e.g. "ant.xml"): under $MSOL_ASSETS_DIR when that is set, else the first
// assets/ directory holding it near the executable (up to four levels up), in the current directory, or in the
// source tree this library was built from. std::invalid_argument naming the places looked in when none has it.
std::string find_asset(const std::string& file);

// What a family expects of its model: the sizes its observations and actions are built on.
struct ModelShape {
  int nq = 0, nv = 0, nu = 0;
};

// Compiles the MJCF file at `path`. A missing or broken file, or a model whose sizes are not `shape`, or whose
// actuators are not limited to [-1, 1], throws std::invalid_argument with one line: "model file PATH: " and
// MuJoCo's own message (or the mismatch).
MjModelPtr load_model(const std::string& path, const ModelShape& shape);

// MuJoCo's own messages: by default it appends warnings to MUJOCO_LOG.TXT in the current directory and ends the
// process on an error. msol installs its handlers before the first model loads (load_model does): a warning goes
// to the sink below (default: one line on stderr, "msol: MuJoCo warning: ..."; the run loop points it at its
// log), and an error throws std::runtime_error("MuJoCo error: ...") instead of returning to MuJoCo, as MuJoCo's
// own bindings do, so that the run stops with one line and keeps its last checkpoint. Idempotent.
void install_mujoco_handlers();
// Where MuJoCo's warnings go (empty: the default); returns the previous sink.
using MujocoWarningSink = void (*)(const char* message);
MujocoWarningSink set_mujoco_warning_sink(MujocoWarningSink sink);

// Loads find_asset(file) once, on first use (families are built for their names and specs without touching files).
class LazyModel {
 public:
  LazyModel(std::string file, ModelShape shape) : file_(std::move(file)), shape_(shape) {}
  const MjModelPtr& get() const;

 private:
  std::string file_;
  ModelShape shape_;
  mutable MjModelPtr model_;
};

}  // namespace msol::envs
