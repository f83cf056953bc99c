// Config: defaults, TOML merging with base files, --set overrides, and that every user mistake is one
// ConfigError line naming the source, key, value and the fix.
#include "io/config.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "temp_dir.h"

namespace msol::io {
namespace {

using testing::TempDir;
using testing::write_text;

ConfigSchema test_schema() {
  ConfigSchema s;
  s.add_int("seed", 1, "Run seed.", 0)
      .add_string("env.family", "taxi", "Task family.", {"taxi", "taxi-directional", "moving-bandits"})
      .add_int("env.time_limit", 50, "Episode step limit.", 1, 10000)
      .add_bool("env.plus_action", false, "Append the last action to the observation.")
      .add_float("train.lr", 3e-4, "Learning rate.", 0.0, {}, /*min_exclusive=*/true)
      .add_float("train.gamma", 0.95, "Discount.", 0.0, 1.0, false, /*max_exclusive=*/true)
      .add_int("train.steps", 1000000, "Environment steps.", 1)
      .add_string("train.name", "run", "Free text.")
      .add_float("train.max_grad_norm", std::numeric_limits<double>::infinity(), "Gradient clip; inf = none.", 0.0);
  return s;
}

// The ConfigError message of fn, or a failure if it throws nothing or something else.
template <typename Fn>
std::string config_error(Fn fn) {
  try {
    fn();
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "not one line: " << msg;
    return msg;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "threw something other than ConfigError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "no ConfigError thrown";
  return {};
}

std::string merge_error(const std::string& toml) {
  Config c(test_schema());
  return config_error([&] { c.merge_string(toml, "configs/x.toml"); });
}

std::string set_error(const std::string& assignment) {
  Config c(test_schema());
  return config_error([&] { c.set(assignment); });
}

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "'" << (needle) << "' not in: " << (haystack)

TEST(Config, StartsWithEveryDefaultReadableThroughTypedGetters) {
  const Config c(test_schema());
  EXPECT_EQ(c.get_int("seed"), 1);
  EXPECT_EQ(c.get_string("env.family"), "taxi");
  EXPECT_FALSE(c.get_bool("env.plus_action"));
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 3e-4);
  EXPECT_TRUE(std::isinf(c.get_float("train.max_grad_norm")));
}

TEST(Config, GettersThrowLogicErrorForAKeyNotInTheSchemaOrOfAnotherType) {
  const Config c(test_schema());
  EXPECT_THROW(c.get_int("train.nope"), std::logic_error);
  EXPECT_THROW(c.get_int("train.lr"), std::logic_error);
  EXPECT_THROW(c.get_string("seed"), std::logic_error);
  EXPECT_THROW(c.get_bool("env.family"), std::logic_error);
}

TEST(Config, MergeStringOverridesOnlyTheKeysItNames) {
  Config c(test_schema());
  c.merge_string("seed = 7\n[train]\nlr = 1e-3\n[env]\nfamily = \"moving-bandits\"\nplus_action = true\n", "x.toml");
  EXPECT_EQ(c.get_int("seed"), 7);
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 1e-3);
  EXPECT_EQ(c.get_string("env.family"), "moving-bandits");
  EXPECT_TRUE(c.get_bool("env.plus_action"));
  EXPECT_EQ(c.get_int("train.steps"), 1000000);
}

TEST(Config, DottedKeysAtTopLevelMeanTheSameAsSections) {
  Config c(test_schema());
  c.merge_string("train.lr = 0.5\n", "x.toml");
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 0.5);
}

TEST(Config, UnknownKeySuggestsTheNearestKey) {
  const std::string msg = merge_error("[train]\nlr_rate = 0.1\n");
  EXPECT_CONTAINS(msg, "configs/x.toml:2:");
  EXPECT_CONTAINS(msg, "unknown key 'train.lr_rate'");
  EXPECT_CONTAINS(msg, "did you mean 'train.lr'?");
}

TEST(Config, MisspeltKeySuggestsTheKeyWithSwappedLetters) {
  EXPECT_CONTAINS(merge_error("[train]\ngamam = 0.9\n"), "did you mean 'train.gamma'?");
}

TEST(Config, KeyInTheWrongSectionSuggestsTheSectionThatHasIt) {
  EXPECT_CONTAINS(merge_error("[env]\nlr = 0.1\n"), "unknown key 'env.lr'; did you mean 'train.lr'?");
}

TEST(Config, UnknownKeyFarFromAnyListsTheKeysOfItsSection) {
  const std::string msg = merge_error("[env]\nzzzzzzzzzzzz = 1\n");
  EXPECT_CONTAINS(msg, "'env.zzzzzzzzzzzz'");
  EXPECT_CONTAINS(msg, "keys of [env]: family, time_limit, plus_action");
}

TEST(Config, UnknownSectionSuggestsTheNearestSection) {
  const std::string msg = merge_error("[trian]\nlr = 0.1\n");
  EXPECT_CONTAINS(msg, "configs/x.toml");
  EXPECT_CONTAINS(msg, "unknown section [trian]; did you mean [train]?");
}

TEST(Config, StringForAFloatKeyIsATypeErrorNamingKeyAndValue) {
  const std::string msg = merge_error("[train]\nlr = \"fast\"\n");
  EXPECT_CONTAINS(msg, "configs/x.toml:2:");
  EXPECT_CONTAINS(msg, "'train.lr' = \"fast\"");
  EXPECT_CONTAINS(msg, "expected a float, got a string");
  EXPECT_CONTAINS(msg, "allowed: float > 0");
}

TEST(Config, IntegerLiteralIsAcceptedForAFloatKey) {
  Config c(test_schema());
  c.merge_string("[train]\nlr = 1\n", "x.toml");
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 1.0);
}

TEST(Config, FloatWithAnIntegralValueIsRejectedForAnIntKey) {
  const std::string msg = merge_error("[train]\nsteps = 1000.0\n");
  EXPECT_CONTAINS(msg, "'train.steps' = 1000.0");
  EXPECT_CONTAINS(msg, "expected an integer, got a float");
  EXPECT_CONTAINS(msg, "write 1000 without a decimal point");
}

TEST(Config, FractionalFloatIsRejectedForAnIntKey) {
  const std::string msg = merge_error("[env]\ntime_limit = 2.5\n");
  EXPECT_CONTAINS(msg, "'env.time_limit' = 2.5");
  EXPECT_CONTAINS(msg, "expected an integer");
  EXPECT_CONTAINS(msg, "integer in [1, 10000]");
}

TEST(Config, IntegerForABoolKeyIsRejected) {
  const std::string msg = merge_error("[env]\nplus_action = 1\n");
  EXPECT_CONTAINS(msg, "'env.plus_action' = 1");
  EXPECT_CONTAINS(msg, "expected a boolean, got an integer (write true or false)");
}

TEST(Config, DateIsRejectedForAStringKey) {
  const std::string msg = merge_error("[train]\nname = 1979-05-27\n");
  EXPECT_CONTAINS(msg, "'train.name' = 1979-05-27");
  EXPECT_CONTAINS(msg, "expected a string, got a date");
}

TEST(Config, IntegerOutOfRangeNamesTheBounds) {
  const std::string msg = merge_error("[env]\ntime_limit = 0\n");
  EXPECT_CONTAINS(msg, "'env.time_limit' = 0: out of range; allowed: integer in [1, 10000]");
  EXPECT_CONTAINS(merge_error("seed = -1\n"), "'seed' = -1: out of range; allowed: integer >= 0");
}

TEST(Config, ExclusiveFloatBoundsRejectTheBoundItself) {
  EXPECT_CONTAINS(merge_error("[train]\nlr = 0.0\n"), "'train.lr' = 0.0: out of range; allowed: float > 0");
  EXPECT_CONTAINS(merge_error("[train]\ngamma = 1.0\n"), "'train.gamma' = 1.0: out of range; allowed: float in [0, 1)");
  Config c(test_schema());
  c.merge_string("[train]\ngamma = 0.0\n", "x.toml");  // the inclusive bound is allowed
  EXPECT_EQ(c.get_float("train.gamma"), 0.0);
}

TEST(Config, NanIsRejectedAndInfinityAllowedWhereInRange) {
  EXPECT_CONTAINS(merge_error("[train]\nlr = nan\n"), "'train.lr' = nan: nan is not allowed");
  EXPECT_CONTAINS(merge_error("[train]\ngamma = inf\n"), "out of range");
  Config c(test_schema());
  c.merge_string("[train]\nmax_grad_norm = inf\n", "x.toml");
  EXPECT_TRUE(std::isinf(c.get_float("train.max_grad_norm")));
}

TEST(Config, StringNotAmongTheChoicesListsThemAndSuggestsTheNearest) {
  const std::string msg = merge_error("[env]\nfamily = \"taxo\"\n");
  EXPECT_CONTAINS(msg, "'env.family' = \"taxo\"");
  EXPECT_CONTAINS(msg, "allowed: one of taxi, taxi-directional, moving-bandits");
  EXPECT_CONTAINS(msg, "did you mean \"taxi\"?");
}

TEST(Config, SyntaxErrorReportsFileLineColumnAndTheParserDescription) {
  const std::string msg = merge_error("seed = 3\n[train]\nlr = = 3\n");
  EXPECT_CONTAINS(msg, "configs/x.toml:3:");
  EXPECT_CONTAINS(msg, "TOML syntax error: ");
}

TEST(Config, NonAsciiOutsideStringsAndCommentsIsASyntaxErrorWithItsPosition) {
  EXPECT_CONTAINS(merge_error("seed = 1\n[train]\nlr = 1e-3 \xc2\xb5\n"),
                  "configs/x.toml:3:11: TOML syntax error: non-ASCII character outside a string or comment");
  EXPECT_CONTAINS(merge_error("s\xc3\xa9"
                              "ed = 1\n"),
                  "configs/x.toml:1:2: TOML syntax error");
  EXPECT_CONTAINS(merge_error("[train]\nname = \"\"\"\\\n\xc2\xa7\"\"\"\n"), "right after a line-ending backslash");
  Config c(test_schema());
  c.merge_string("# caf\xc3\xa9 \xe2\x9c\x93\n[train] # \xc2\xb5\nname = \"caf\xc3\xa9 \\\" \xc2\xb5\" # \xc3\xa9\n",
                 "x.toml");
  EXPECT_EQ(c.get_string("train.name"), "caf\xc3\xa9 \" \xc2\xb5");
  c.merge_string("[train]\nname = \'\'\'x \xc3\xa9\n\xc3\xa9\'\'\'\'\n", "x.toml");
  EXPECT_EQ(c.get_string("train.name"), "x \xc3\xa9\n\xc3\xa9\'");
  c.merge_string("[train]\nname = \"\"\"a\\n\xc3\xa9 \"\" \xc3\xa9\"\"\"\n", "x.toml");
  EXPECT_EQ(c.get_string("train.name"), "a\n\xc3\xa9 \"\" \xc3\xa9");
}

TEST(Config, NestedTablesDeeperThanOneSectionAreRejected) {
  const std::string msg = merge_error("[train.optimizer]\nlr = 1\n");
  EXPECT_CONTAINS(msg, "'train.optimizer' is a nested table; sections are one level deep");
}

TEST(Config, ArraysAreRejected) {
  EXPECT_CONTAINS(merge_error("[train]\nlr = [0.1, 0.2]\n"), "'train.lr' = [0.1, 0.2]: arrays are not supported");
  EXPECT_CONTAINS(merge_error("[[train]]\nlr = 0.1\n"), "'train' is a section, not a key");
}

TEST(Config, SectionWrittenAsAKeyAndKeyWrittenAsASectionAreExplained) {
  EXPECT_CONTAINS(merge_error("train = 3\n"), "'train' is a section, not a key; write its keys under [train]");
  EXPECT_CONTAINS(merge_error("[seed]\nx = 1\n"), "'seed' is a top-level key, not a section");
}

TEST(Config, ErrorMessagesStayOnOneLineEvenForKeysWithLineBreaks) {
  const std::string msg = merge_error("[train]\n\"a\\nb\" = 1\n");
  EXPECT_CONTAINS(msg, "'train.a\\nb'");
}

TEST(Config, FailedMergeLeavesTheConfigUnchanged) {
  Config c(test_schema());
  EXPECT_THROW(c.merge_string("[train]\nlr = 0.1\nsteps = -5\n", "x.toml"), ConfigError);
  EXPECT_EQ(c, Config(test_schema()));
}

TEST(Config, MissingFileIsReportedWithItsPath) {
  Config c(test_schema());
  const std::string msg = config_error([&] { c.merge_file("/nonexistent/dir/x.toml"); });
  EXPECT_EQ(msg, "config file '/nonexistent/dir/x.toml' not found");
}

TEST(Config, FileErrorsNameTheFilePath) {
  TempDir dir;
  write_text(dir.file("bad.toml"), "[train]\nlr_rate = 1\n");
  Config c(test_schema());
  const std::string msg = config_error([&] { c.merge_file(dir.file("bad.toml")); });
  EXPECT_CONTAINS(msg, dir.file("bad.toml") + ":2:11: unknown key 'train.lr_rate'");
}

TEST(Config, BaseFileIsMergedFirstAndTheIncludingFileWins) {
  TempDir dir;
  write_text(dir.file("common/base.toml"), "seed = 3\n[train]\nlr = 0.1\nsteps = 10\n");
  write_text(dir.file("exp/child.toml"), "base = \"../common/base.toml\"\n[train]\nsteps = 20\n");
  Config c(test_schema());
  c.merge_file(dir.file("exp/child.toml"));
  EXPECT_EQ(c.get_int("seed"), 3);
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 0.1);
  EXPECT_EQ(c.get_int("train.steps"), 20);
}

TEST(Config, BaseChainsAreMergedRecursively) {
  TempDir dir;
  write_text(dir.file("a.toml"), "seed = 1\n[train]\nlr = 0.1\nsteps = 1\n");
  write_text(dir.file("b.toml"), "base = \"a.toml\"\n[train]\nlr = 0.2\nsteps = 2\n");
  write_text(dir.file("c.toml"), "base = \"b.toml\"\n[train]\nsteps = 3\n");
  Config c(test_schema());
  c.merge_file(dir.file("c.toml"));
  EXPECT_EQ(c.get_int("seed"), 1);
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 0.2);
  EXPECT_EQ(c.get_int("train.steps"), 3);
}

TEST(Config, BaseCycleIsDetectedAndShowsTheChain) {
  TempDir dir;
  write_text(dir.file("a.toml"), "base = \"b.toml\"\n");
  write_text(dir.file("b.toml"), "base = \"a.toml\"\n");
  Config c(test_schema());
  const std::string msg = config_error([&] { c.merge_file(dir.file("a.toml")); });
  EXPECT_CONTAINS(msg, "forms a cycle");
  EXPECT_CONTAINS(msg, "a.toml -> ");
  EXPECT_CONTAINS(msg, "b.toml -> ");
}

TEST(Config, FileThatIsItsOwnBaseIsACycle) {
  TempDir dir;
  write_text(dir.file("self.toml"), "base = \"./self.toml\"\n");
  Config c(test_schema());
  EXPECT_CONTAINS(config_error([&] { c.merge_file(dir.file("self.toml")); }), "forms a cycle");
}

TEST(Config, MissingBaseNamesTheIncludingFileAndTheBasePath) {
  TempDir dir;
  write_text(dir.file("child.toml"), "base = \"gone.toml\"\n");
  Config c(test_schema());
  const std::string msg = config_error([&] { c.merge_file(dir.file("child.toml")); });
  EXPECT_CONTAINS(msg, dir.file("child.toml") + ": base: config file '");
  EXPECT_CONTAINS(msg, "gone.toml' not found");
}

TEST(Config, BaseMustBeAString) { EXPECT_CONTAINS(merge_error("base = 3\n"), "'base' = 3: expected a string"); }

TEST(Config, ErrorsInABaseFileNameTheBaseFile) {
  TempDir dir;
  write_text(dir.file("base.toml"), "[train]\nlr = -1.0\n");
  write_text(dir.file("child.toml"), "base = \"base.toml\"\n");
  Config c(test_schema());
  const std::string msg = config_error([&] { c.merge_file(dir.file("child.toml")); });
  EXPECT_CONTAINS(msg, "base.toml:2:");
  EXPECT_CONTAINS(msg, "'train.lr' = -1.0: out of range");
}

TEST(Config, SetParsesTomlValues) {
  Config c(test_schema());
  c.set("train.lr=1e-3");
  c.set("env.plus_action=true");
  c.set("seed=7");
  c.set("train.steps = 500");
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 1e-3);
  EXPECT_TRUE(c.get_bool("env.plus_action"));
  EXPECT_EQ(c.get_int("seed"), 7);
  EXPECT_EQ(c.get_int("train.steps"), 500);
}

TEST(Config, SetTakesABareWordAsAString) {
  Config c(test_schema());
  c.set("env.family=taxi-directional");
  EXPECT_EQ(c.get_string("env.family"), "taxi-directional");
}

TEST(Config, SetOfAStringKeyKeepsTheTextEvenIfItLooksLikeANumber) {
  Config c(test_schema());
  c.set("train.name=2024");
  EXPECT_EQ(c.get_string("train.name"), "2024");
  c.set("train.name=\"quoted, with = sign\"");
  EXPECT_EQ(c.get_string("train.name"), "quoted, with = sign");
  c.set("train.name=a=b");
  EXPECT_EQ(c.get_string("train.name"), "a=b");
  c.set("train.name=");
  EXPECT_EQ(c.get_string("train.name"), "");
}

TEST(Config, SetWithoutEqualsSignIsAnError) {
  const std::string msg = set_error("train.lr");
  EXPECT_CONTAINS(msg, "--set \"train.lr\": missing '='; expected section.key=value");
}

TEST(Config, SetWithAnEmptyKeyIsAnError) { EXPECT_CONTAINS(set_error("=3"), "--set \"=3\": empty key"); }

TEST(Config, SetOfAnUnknownKeySuggestsTheNearest) {
  const std::string msg = set_error("train.lrr=0.1");
  EXPECT_CONTAINS(msg, "--set: unknown key 'train.lrr'; did you mean 'train.lr'?");
  EXPECT_CONTAINS(set_error("trian.lr=0.1"), "did you mean 'train.lr'?");
}

TEST(Config, SetAppliesTheSameTypeAndRangeChecks) {
  EXPECT_CONTAINS(set_error("train.lr=abc"), "--set: 'train.lr' = \"abc\": expected a float, got a string");
  EXPECT_CONTAINS(set_error("train.steps=1e6"), "write 1000000 without a decimal point");
  EXPECT_CONTAINS(set_error("env.time_limit=99999"),
                  "'env.time_limit' = 99999: out of range; allowed: integer in [1, 10000]");
  EXPECT_CONTAINS(set_error("env.plus_action=yes"), "'env.plus_action' = \"yes\": expected a boolean");
  EXPECT_CONTAINS(set_error("env.family=taxo"), "did you mean \"taxi\"?");
  EXPECT_CONTAINS(set_error("train.lr=[1, 2]"), "--set: 'train.lr' = [1, 2]: an array is not supported");
}

TEST(Config, SetOfBaseIsRefused) { EXPECT_CONTAINS(set_error("base=x.toml"), "only valid inside a config file"); }

TEST(Config, FailedSetLeavesTheValueUnchanged) {
  Config c(test_schema());
  EXPECT_THROW(c.set("train.lr=-1"), ConfigError);
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 3e-4);
}

TEST(Config, SetValueIsValidatedLikeTheOthers) {
  Config c(test_schema());
  c.set_value("train.lr", int64_t{2});
  EXPECT_DOUBLE_EQ(c.get_float("train.lr"), 2.0);
  c.set_value("env.family", "moving-bandits");
  EXPECT_EQ(c.get_string("env.family"), "moving-bandits");
  EXPECT_CONTAINS(config_error([&] { c.set_value("train.steps", 5.0); }),
                  "set_value: 'train.steps' = 5.0: expected an integer");
  EXPECT_CONTAINS(config_error([&] { c.set_value("train.lrr", 1.0); }), "did you mean 'train.lr'?");
  EXPECT_CONTAINS(config_error([&] { c.set_value("train.name", std::string("\xff")); }), "not valid UTF-8");
}

TEST(Config, ToTomlWritesEveryKeyGroupedBySectionWithItsDocAbove) {
  const std::string toml = Config(test_schema()).to_toml();
  EXPECT_CONTAINS(toml, "# Run seed. [integer >= 0]\nseed = 1\n");
  EXPECT_CONTAINS(toml, "[env]\n");
  EXPECT_CONTAINS(toml, "# Learning rate. [float > 0]\nlr = 0.0003\n");
  EXPECT_CONTAINS(toml, "max_grad_norm = inf\n");
  EXPECT_LT(toml.find("seed = 1"), toml.find("[env]"));
  EXPECT_LT(toml.find("[env]"), toml.find("[train]"));
  EXPECT_LT(toml.find("family ="), toml.find("[train]"));
}

TEST(Config, ToTomlParsesBackToAnEqualConfig) {
  Config c(test_schema());
  c.set("seed=123456789012");
  c.set("train.lr=0.1");
  c.set_value("train.gamma", 1.0 / 3.0);
  c.set_value("train.max_grad_norm", 1e300);
  c.set("env.family=moving-bandits");
  c.set("env.plus_action=true");
  c.set_value("train.name",
              std::string("quote \" backslash \\ newline \n tab \t bell \x07 unicode \xc3\xa9 # not a comment"));
  Config back(test_schema());
  back.merge_string(c.to_toml(), "resolved.toml");
  EXPECT_EQ(back, c);
  EXPECT_EQ(back.get_string("train.name"), c.get_string("train.name"));
  EXPECT_EQ(back.get_float("train.gamma"), 1.0 / 3.0);
}

TEST(Config, ToJsonNestsSectionsAndKeepsTopLevelKeys) {
  Config c(test_schema());
  c.set("train.lr=0.5");
  const nlohmann::json j = c.to_json();
  EXPECT_EQ(j["seed"], 1);
  EXPECT_EQ(j["train"]["lr"], 0.5);
  EXPECT_EQ(j["env"]["family"], "taxi");
  EXPECT_EQ(j["env"]["plus_action"], false);
  EXPECT_TRUE(j["train"]["max_grad_norm"].is_null());  // JSON has no infinity
}

TEST(Config, EqualityComparesValues) {
  Config a(test_schema()), b(test_schema());
  EXPECT_EQ(a, b);
  b.set("seed=2");
  EXPECT_NE(a, b);
}

TEST(ConfigSchema, RejectsMalformedDuplicateAndSelfContradictoryKeys) {
  ConfigSchema s;
  s.add_int("train.steps", 1, "x");
  EXPECT_THROW(s.add_int("train.steps", 1, "again"), std::logic_error);
  EXPECT_THROW(s.add_int("a.b.c", 1, "two dots"), std::logic_error);
  EXPECT_THROW(s.add_int(".x", 1, "empty section"), std::logic_error);
  EXPECT_THROW(s.add_int("a b", 1, "space"), std::logic_error);
  EXPECT_THROW(s.add_int("base", 1, "reserved"), std::logic_error);
  EXPECT_THROW(s.add_int("train", 1, "a section"), std::logic_error);
  EXPECT_THROW(s.add_int("x.y", 0, "default below min", 1), std::logic_error);
  EXPECT_THROW(s.add_float("x.z", 0.0, "default on exclusive bound", 0.0, {}, true), std::logic_error);
  EXPECT_THROW(s.add_string("x.w", "c", "default not a choice", {"a", "b"}), std::logic_error);
}

TEST(ConfigSchema, DescribesWhatEachKeyAllows) {
  const ConfigSchema s = test_schema();
  EXPECT_EQ(s.find("train.gamma")->allowed(), "float in [0, 1)");
  EXPECT_EQ(s.find("train.lr")->allowed(), "float > 0");
  EXPECT_EQ(s.find("env.time_limit")->allowed(), "integer in [1, 10000]");
  EXPECT_EQ(s.find("env.family")->allowed(), "one of taxi, taxi-directional, moving-bandits");
  EXPECT_EQ(s.find("train.name")->allowed(), "string");
  EXPECT_EQ(s.sections(), (std::vector<std::string>{"env", "train"}));
}

}  // namespace
}  // namespace msol::io
