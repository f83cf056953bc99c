// The common part of the MuJoCo environments: one mjData per environment over its family's shared mjModel,
// continuous actions written to the actuators' controls and held for `frame_skip` physics steps, the episode
// counter, and the full state for checkpoints (time, qpos, qvel, act and the solver's warm start, so that a
// restored episode continues bitwise). A concrete env says how an episode starts, what a step earns, what it
// observes and which task state it keeps beside the physics.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "envs/env.h"
#include "envs/mujoco_model.h"

struct mjData_;

namespace msol::envs {

// The two goals of the bandit families (point-bandits, ant-bandits, ant-directions) as their task state:
// goals[g][axis] written to and read from g0x, g0y, g1x, g1y.
inline void write_goals(const double (&goals)[2][2], double* out) {
  for (int g = 0; g < 2; ++g)
    for (int axis = 0; axis < 2; ++axis) out[2 * g + axis] = goals[g][axis];
}
inline void read_goals(double (&goals)[2][2], const double* in) {
  for (int g = 0; g < 2; ++g)
    for (int axis = 0; axis < 2; ++axis) goals[g][axis] = in[2 * g + axis];
}

class MujocoEnv : public Env {
 public:
  // `name` starts error messages; `task_state_size` values of the concrete env's own state (goals, ...) follow
  // the physics in save_state().
  MujocoEnv(std::string name, MjModelPtr model, int frame_skip, int time_limit, int obs_dim, size_t task_state_size);
  ~MujocoEnv() override;
  MujocoEnv(const MujocoEnv&) = delete;
  MujocoEnv& operator=(const MujocoEnv&) = delete;

  const EnvSpec& spec() const final { return spec_; }
  void reset(Rng& rng) final;
  StepOutcome step(int action, Rng& rng) final;  // std::logic_error: the actions are continuous
  // Checks the action (action_violation), holds it for frame_skip physics steps, then scores the step.
  // std::runtime_error if MuJoCo reports the simulation unstable (it would reset it silently otherwise).
  StepOutcome step_continuous(const float* action, Rng& rng) final;
  void write_obs_index(int64_t* out) const final;  // std::logic_error: dense observations
  // [elapsed, time, qpos (nq), qvel (nv), act (na), qacc_warmstart (nv), task state]; load_state checks the
  // size, finiteness and the step counter (std::invalid_argument, the env unchanged).
  std::vector<double> save_state() const final;
  void load_state(const std::vector<double>& state) final;

  // Puts the body at qpos/qvel (sizes nq, nv) in the middle of the current episode, for tests and pictures.
  void set_physics(const std::vector<double>& qpos, const std::vector<double>& qvel);
  int nq() const;
  int nv() const;
  const double* qpos() const;
  const double* qvel() const;
  double physics_time() const;
  double control_dt() const { return control_dt_; }  // seconds per step: the model's timestep x frame_skip
  int frame_skip() const { return frame_skip_; }
  const MjModelPtr& model() const { return model_; }

 protected:
  // A new episode: the physics is at the model's reference pose, at rest; set qpos/qvel (mutable_qpos()) and the
  // task state from rng. mj_forward runs afterwards.
  virtual void start_episode(Rng& rng) = 0;
  // The reward and termination of the step just simulated; qpos_before is qpos before it (truncation is set by
  // the base).
  virtual StepOutcome score(const std::vector<double>& qpos_before, const float* action) = 0;
  virtual void write_task_state(double* out) const = 0;
  // Reads what write_task_state wrote (finite values; std::invalid_argument if they break the env's rules).
  virtual void read_task_state(const double* in) = 0;
  double* mutable_qpos();
  double* mutable_qvel();
  const mjData_* data() const { return data_.get(); }  // bodies' world positions (xpos, xmat) and the rest

 private:
  int instability_count() const;
  int buffer_overflow_count() const;  // MuJoCo's constraint- and contact-buffer-full warnings so far

  std::string name_;
  MjModelPtr model_;
  std::unique_ptr<mjData_, void (*)(mjData_*)> data_;
  int frame_skip_;
  double control_dt_;
  size_t task_state_size_;
  EnvSpec spec_;
  std::vector<double> qpos_before_;
};

}  // namespace msol::envs
