// The MuJoCo environments' stepping, reset and state (mujoco_env.h).
#include "envs/mujoco_env.h"

#include <fmt/format.h>
#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace msol::envs {
namespace {

void delete_data(mjData_* d) { mj_deleteData(d); }

}  // namespace

MujocoEnv::MujocoEnv(std::string name, MjModelPtr model, int frame_skip, int time_limit, int obs_dim,
                     size_t task_state_size)
    : name_(std::move(name)),
      model_(std::move(model)),
      data_(nullptr, delete_data),
      frame_skip_(frame_skip),
      control_dt_(0.0),
      task_state_size_(task_state_size) {
  if (!model_) throw std::invalid_argument(fmt::format("{}: no model", name_));
  if (frame_skip_ < 1) throw std::invalid_argument(fmt::format("{}: frame_skip must be at least 1", name_));
  if (time_limit <= 0) throw std::invalid_argument(fmt::format("{}: time_limit must be positive", name_));
  data_.reset(mj_makeData(model_.get()));
  if (!data_) throw std::runtime_error(fmt::format("{}: MuJoCo could not allocate the simulation data", name_));
  control_dt_ = model_->opt.timestep * frame_skip_;
  spec_.obs_dim = obs_dim;
  spec_.time_limit = time_limit;
  spec_.action_dim = model_->nu;
  for (int u = 0; u < model_->nu; ++u) {
    spec_.action_low.push_back(float(model_->actuator_ctrlrange[2 * u]));
    spec_.action_high.push_back(float(model_->actuator_ctrlrange[2 * u + 1]));
  }
  qpos_before_.assign(size_t(model_->nq), 0.0);
}

MujocoEnv::~MujocoEnv() = default;

int MujocoEnv::nq() const { return model_->nq; }
int MujocoEnv::nv() const { return model_->nv; }
const double* MujocoEnv::qpos() const { return data_->qpos; }
const double* MujocoEnv::qvel() const { return data_->qvel; }
double* MujocoEnv::mutable_qpos() { return data_->qpos; }
double* MujocoEnv::mutable_qvel() { return data_->qvel; }
double MujocoEnv::physics_time() const { return data_->time; }

int MujocoEnv::buffer_overflow_count() const {
  return data_->warning[mjWARN_CNSTRFULL].number + data_->warning[mjWARN_CONTACTFULL].number;
}

int MujocoEnv::instability_count() const {
  return data_->warning[mjWARN_BADQACC].number + data_->warning[mjWARN_BADQPOS].number +
         data_->warning[mjWARN_BADQVEL].number;
}

void MujocoEnv::reset(Rng& rng) {
  mj_resetData(model_.get(), data_.get());
  start_episode(rng);
  mj_forward(model_.get(), data_.get());
  elapsed_ = 0;
}

StepOutcome MujocoEnv::step(int /*action*/, Rng& /*rng*/) {
  throw std::logic_error(fmt::format("{}: actions are {} floats; use step_continuous", name_, spec_.action_dim));
}

StepOutcome MujocoEnv::step_continuous(const float* action, Rng& /*rng*/) {
  const std::string why = action_violation(spec_, action);
  if (!why.empty()) throw std::invalid_argument(fmt::format("{}: action {}", name_, why));
  std::copy(data_->qpos, data_->qpos + model_->nq, qpos_before_.begin());
  for (int u = 0; u < model_->nu; ++u) data_->ctrl[u] = double(action[u]);
  const int unstable = instability_count(), overflows = buffer_overflow_count();
  for (int k = 0; k < frame_skip_; ++k) mj_step(model_.get(), data_.get());
  if (instability_count() != unstable)
    throw std::runtime_error(fmt::format("{}: MuJoCo found the simulation unstable at step {} of the episode (time "
                                         "{:.3f} s) and would reset it", name_, elapsed_ + 1, data_->time));
  // A full constraint or contact buffer makes MuJoCo drop constraints silently: a different simulation.
  if (buffer_overflow_count() != overflows)
    throw std::runtime_error(fmt::format("{}: the model's constraint buffers overflowed at step {} of the episode "
                                         "(more than njmax = {} rows or nconmax = {} contacts): raise them in the "
                                         "model's <size> element", name_, elapsed_ + 1, model_->njmax, model_->nconmax));
  ++elapsed_;
  StepOutcome out = score(qpos_before_, action);
  out.truncated = !out.terminated && elapsed_ >= spec_.time_limit;
  return out;
}

void MujocoEnv::write_obs_index(int64_t* /*out*/) const {
  throw std::logic_error(fmt::format("{} has dense observations; use write_obs", name_));
}

std::vector<double> MujocoEnv::save_state() const {
  const mjModel* m = model_.get();
  const mjData* d = data_.get();
  std::vector<double> s;
  s.reserve(2 + size_t(m->nq + 2 * m->nv + m->na) + task_state_size_);
  s.push_back(double(elapsed_));
  s.push_back(d->time);
  s.insert(s.end(), d->qpos, d->qpos + m->nq);
  s.insert(s.end(), d->qvel, d->qvel + m->nv);
  s.insert(s.end(), d->act, d->act + m->na);
  s.insert(s.end(), d->qacc_warmstart, d->qacc_warmstart + m->nv);
  s.resize(s.size() + task_state_size_);
  write_task_state(s.data() + s.size() - task_state_size_);
  return s;
}

void MujocoEnv::load_state(const std::vector<double>& s) {
  const mjModel* m = model_.get();
  const size_t expected = 2 + size_t(m->nq + 2 * m->nv + m->na) + task_state_size_;
  if (s.size() != expected)
    throw std::invalid_argument(fmt::format("{}: state has {} values, expected {}", name_, s.size(), expected));
  for (size_t i = 0; i < s.size(); ++i)
    if (!std::isfinite(s[i])) throw std::invalid_argument(fmt::format("{}: state value {} is not finite", name_, i));
  if (!(s[0] >= 0 && s[0] <= spec_.time_limit) || s[0] != std::floor(s[0]))
    throw std::invalid_argument(
        fmt::format("{}: state elapsed steps = {} is not an integer in [0, {}]", name_, s[0], spec_.time_limit));
  const double* p = s.data() + 2;
  const double* task = s.data() + expected - task_state_size_;
  read_task_state(task);  // first: it may refuse, and the physics below cannot
  mjData* d = data_.get();
  d->time = s[1];
  std::copy(p, p + m->nq, d->qpos);
  p += m->nq;
  std::copy(p, p + m->nv, d->qvel);
  p += m->nv;
  std::copy(p, p + m->na, d->act);
  p += m->na;
  mj_forward(m, d);
  // After mj_forward: the warm start is the last step's accelerations, which the next step's solver starts from.
  std::copy(p, p + m->nv, d->qacc_warmstart);
  elapsed_ = int(s[0]);
}

void MujocoEnv::set_physics(const std::vector<double>& qpos, const std::vector<double>& qvel) {
  if (qpos.size() != size_t(model_->nq) || qvel.size() != size_t(model_->nv))
    throw std::invalid_argument(fmt::format("{}: set_physics needs {} qpos and {} qvel values, got {} and {}", name_,
                                            model_->nq, model_->nv, qpos.size(), qvel.size()));
  std::copy(qpos.begin(), qpos.end(), data_->qpos);
  std::copy(qvel.begin(), qvel.end(), data_->qvel);
  mj_forward(model_.get(), data_.get());
}

}  // namespace msol::envs
