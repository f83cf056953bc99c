// `msol play`'s library side: the session a request names (with the valid tasks when it names none), the action
// list, the key map, and the reporter's JSON lines and boards for a scripted and a keyed episode.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "envs/play.h"

namespace msol::envs {
namespace {

PlayRequest taxi_request(const std::string& task = "R-G") {
  PlayRequest r;
  r.family = "taxi";
  r.task = task;
  r.seed = 3;
  return r;
}

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

std::string error_of(const PlayRequest& r) {
  try {
    PlaySession s(r);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(Play, ARequestWithoutAValidTaskNamesTheTasksOfThePhase) {
  EXPECT_NE(error_of(taxi_request("X-Y")).find("valid tasks: R-G"), std::string::npos);
  EXPECT_NE(error_of(taxi_request("")).find("--task is required"), std::string::npos);
  PlayRequest no_family = taxi_request();
  no_family.family = "";
  EXPECT_NE(error_of(no_family).find("families: taxi"), std::string::npos);
  PlayRequest bad_phase = taxi_request();
  bad_phase.phase = "eval";
  EXPECT_NE(error_of(bad_phase).find("use train or test"), std::string::npos);
}

TEST(Play, ActionsAreNumbersOfTheFamilysActionsSeparatedBySpacesOrCommas) {
  const std::vector<std::string> names = {"noop", "up", "down"};
  EXPECT_EQ(parse_actions("1, 2\n0", names), (std::vector<int>{1, 2, 0}));
  EXPECT_THROW(parse_actions("1,x", names), std::invalid_argument);
  try {
    parse_actions("3", names);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("actions are 0 noop, 1 up, 2 down"), std::string::npos) << e.what();
  }
}

TEST(Play, AScriptedJsonEpisodePrintsTheResetThenOneObjectPerStepAndNoBoard) {
  PlaySession s(taxi_request());
  std::ostringstream out, board;
  PlayReporter report(out, board, true, false, s.action_names);
  report.reset(*s.env);
  play_script(s, parse_actions("1,5,1,1", s.action_names), report);
  const std::vector<std::string> l = lines(out.str());
  ASSERT_GE(l.size(), 2u) << out.str();
  EXPECT_TRUE(nlohmann::json::parse(l[0]).at("action").is_null());
  EXPECT_EQ(nlohmann::json::parse(l[1]).at("t"), 1);
  EXPECT_TRUE(board.str().empty());
}

TEST(Play, KeysMapToDigitsNoopTheFamilysKeysOrQuit) {
  const std::vector<KeyBinding> keys = {{'w', 1}};
  EXPECT_EQ(action_for_key('3', keys, 6), 3);
  EXPECT_EQ(action_for_key('7', keys, 6), kUnknownKey);
  EXPECT_EQ(action_for_key('.', keys, 6), 0);
  EXPECT_EQ(action_for_key('w', keys, 6), 1);
  for (int quit : {int('q'), int('Q'), 3, 4, -1}) EXPECT_EQ(action_for_key(quit, keys, 6), kQuitKey) << quit;
  EXPECT_EQ(action_for_key('z', keys, 6), kUnknownKey);
}

TEST(Play, AKeyedEpisodeSaysWhichKeysAreNotActionsAndStopsAtQuit) {
  PlaySession s(taxi_request());
  std::ostringstream out, board, messages;
  PlayReporter report(out, board, false, true, s.action_names);
  std::vector<int> keys = {'z', '1', 'q'};
  size_t next = 0;
  play_keys(s, [&] { return keys[next++]; }, report, messages);
  EXPECT_EQ(messages.str(), "not an action key\n");
  EXPECT_NE(out.str().find("t=1 action 1"), std::string::npos) << out.str();
  EXPECT_NE(out.str().find("stopped after 1 steps"), std::string::npos) << out.str();
}

TEST(Play, TheHelpListsEveryFamilysKeys) {
  const std::string help = play_help();
  for (const std::string& name : family_names()) EXPECT_NE(help.find(name), std::string::npos) << name;
}

}  // namespace
}  // namespace msol::envs
