// What `msol watch` shows of a replay (inspect/replay.h): one step as a JSON object, or the terminal view (a
// header, what happened at the step, the frame and the options' timeline so far, redrawn or traced line by line).
#pragma once

#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>

#include "inspect/replay.h"

namespace msol::train {

// episode, t, action, action_name, reward, return, option, option_label, primitive, terminated_option,
// master_chose, terminated, truncated and the state's readable values.
nlohmann::ordered_json watch_step_json(const Replay& replay, int episode, const ReplayStep& s);

class WatchScreen {
 public:
  // clear: redraw in place (a terminal); frames of one line are traced one step per line instead.
  WatchScreen(std::ostream& out, const Replay& replay, const ReplayOptions& options, bool clear);
  void start(int episode, int episodes);
  void step(const ReplayStep& s);
  void finish(const ReplayStep& s);

 private:
  void draw(const std::string& line, const std::string& event, const std::string& frame);
  std::ostream& out_;
  const Replay& replay_;
  bool clear_, trace_;
  std::string title_, episode_, timeline_, previous_label_;
};

}  // namespace msol::train
