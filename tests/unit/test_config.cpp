// The checked config loader: typed reads, ranges, unknown keys, file and line in every error.
#include <gtest/gtest.h>

#include "config/bench_config.h"
#include "config/section.h"

using metabench::config::ConfigError;
using metabench::config::Section;

namespace {

std::string errorOf(const std::string& text, void (*use)(Section&)) {
  try {
    auto root = Section::parse(text, "bench.toml");
    use(*root);
    root->finish();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Section, ReadsTypedValuesWithDefaults) {
  auto root = Section::parse("a = 1.5\nb = 3\nc = true\nd = \"x\"\n[t]\ne = [1, 2.5]\n", "f.toml");
  EXPECT_DOUBLE_EQ(root->number("a", 0, 0, 10), 1.5);
  EXPECT_DOUBLE_EQ(root->number("b", 0, 0, 10), 3.0);  // integers are numbers too
  EXPECT_EQ(root->integer("b", 0, 0, 10), 3);
  EXPECT_TRUE(root->boolean("c", false));
  EXPECT_EQ(root->string("d", ""), "x");
  EXPECT_DOUBLE_EQ(root->number("missing", 7, 0, 10), 7.0);
  auto t = root->requireSection("t");
  EXPECT_EQ(t->numbers("e", {}), (std::vector<double>{1, 2.5}));
  EXPECT_NO_THROW(root->finish());
}

struct BadCase {
  const char* text;
  void (*use)(Section&);
  const char* expected;  // substring of the message
};

class SectionErrors : public ::testing::TestWithParam<BadCase> {};

TEST_P(SectionErrors, NameFileLineAndKey) {
  const auto& c = GetParam();
  std::string message = errorOf(c.text, c.use);
  EXPECT_NE(message.find(c.expected), std::string::npos) << message;
}

INSTANTIATE_TEST_SUITE_P(
    All, SectionErrors,
    ::testing::Values(BadCase{"x = 1\nspeed = 5\n", [](Section& s) { s.number("x", 0, 0, 9); },
                              "bench.toml:2: key 'speed': unknown key"},
                      BadCase{"[stage]\nmax_mm = \"far\"\n",
                              [](Section& s) { s.requireSection("stage")->number("max_mm", 0, 0, 9); },
                              "bench.toml:2: key 'stage.max_mm': expected a number, got a string"},
                      BadCase{"v = 12\n", [](Section& s) { s.number("v", 0, 0, 10); },
                              "bench.toml:1: key 'v': value 12 is out of range"},
                      BadCase{"[a]\n[a.b]\nzz = 1\n",
                              [](Section& s) { s.requireSection("a")->requireSection("b"); },
                              "key 'a.b.zz': unknown key"},
                      BadCase{"x = = 1\n", [](Section&) {}, "bench.toml:1:"},
                      BadCase{"m = \"fast\"\n",
                              [](Section& s) {
                                s.choice("m", "real", {"real", "simulated"});
                              },
                              "'fast' is not one of: real, simulated"},
                      // Found by fuzz_config: arrays let nan and inf through to drivers and marker ids.
                      BadCase{"[t]\nids = [1, nan]\n",
                              [](Section& s) { s.requireSection("t")->numbers("ids", {}); },
                              "bench.toml:2: key 't.ids': item 2 is nan, expected a finite number"},
                      BadCase{"xs = [-inf]\n", [](Section& s) { s.numbers("xs", {}); },
                              "key 'xs': item 1 is -inf, expected a finite number"}));

TEST(BenchConfig, UnknownDeviceTableNeedsDriver) {
  auto root = Section::parse("[devices.gauge]\ncapacity_n = 5\n", "b.toml");
  try {
    metabench::config::parseBenchConfig(root);
    FAIL() << "expected an error";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), "devices.gauge.driver");
  }
}

TEST(BenchConfig, MissingFileIsAnError) {
  EXPECT_THROW(metabench::config::loadBenchConfig("/nonexistent/bench.toml"), ConfigError);
}

namespace {

// The message parseBenchConfig gives for `text` (with a minimal [devices] table), "" when it is accepted.
std::string labError(const std::string& text) {
  try {
    auto root = Section::parse(text + "\n[devices.gauge]\ndriver = \"sim-gauge\"\n", "bench.toml");
    metabench::config::parseBenchConfig(root);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(LabConfig, AbsentMeansNoReplication) {
  auto root = Section::parse("[devices.gauge]\ndriver = \"sim-gauge\"\n", "bench.toml");
  auto cfg = metabench::config::parseBenchConfig(root);
  EXPECT_FALSE(cfg.lab.has_value());
  EXPECT_EQ(cfg.id, "");
}

TEST(LabConfig, ReadsUrlPolicyAndBenchId) {
  auto root = Section::parse(
      "[bench]\nid = \"bench-a\"\n[lab]\nurl = \"postgresql://metabench@lab-server:5432/lab\"\n"
      "password_file = \"/etc/metabench/lab.pgpass\"\nsamples = \"all\"\n[devices.gauge]\n"
      "driver = \"sim-gauge\"\n",
      "bench.toml");
  auto cfg = metabench::config::parseBenchConfig(root);
  ASSERT_TRUE(cfg.lab.has_value());
  EXPECT_EQ(cfg.id, "bench-a");
  EXPECT_EQ(cfg.lab->url, "postgresql://metabench@lab-server:5432/lab");
  EXPECT_EQ(cfg.lab->password_file, "/etc/metabench/lab.pgpass");
  EXPECT_EQ(cfg.lab->samples, metabench::config::LabConfig::Samples::kAll);
}

struct LabBadCase {
  const char* text;
  const char* expected;  // substring of the message
};

class LabConfigErrors : public ::testing::TestWithParam<LabBadCase> {};

TEST_P(LabConfigErrors, SayWhatIsWrong) {
  std::string message = labError(GetParam().text);
  EXPECT_NE(message.find(GetParam().expected), std::string::npos) << message;
}

INSTANTIATE_TEST_SUITE_P(
    All, LabConfigErrors,
    ::testing::Values(
        LabBadCase{"[lab]\nurl = \"postgresql://u@h/lab\"\n", "[lab] needs [bench] id"},
        LabBadCase{"[bench]\nid = \"a\"\n[lab]\nurl = \"postgresql://u:secret@h/lab\"\n",
                   "key 'lab.url': the lab URL holds a password"},
        LabBadCase{"[bench]\nid = \"a\"\n[lab]\nurl = \"postgresql://u@h/lab?password=x\"\n",
                   "the lab URL holds a password"},
        LabBadCase{"[bench]\nid = \"a\"\n[lab]\nurl = \"mysql://u@h/lab\"\n", "expected a URL postgresql://"},
        LabBadCase{"[bench]\nid = \"a\"\n[lab]\nurl = \"postgresql://u@h:5432\"\n", "names no database"},
        LabBadCase{"[bench]\nid = \"a\"\n[lab]\n", "key 'lab.url'"},
        LabBadCase{"[bench]\nid = \"a\"\n[lab]\nurl = \"postgresql://u@h/lab\"\nsamples = \"some\"\n",
                   "'some' is not one of: summary, all"},
        LabBadCase{"[bench]\nid = \"Bench A\"\n", "key 'bench.id': a bench id may hold only"},
        LabBadCase{"[bench]\nid = \"\"\n", "a bench id has 1 to 63 characters"},
        LabBadCase{"[bench]\nid = \"-a\"\n", "starts with a letter or digit"},
        LabBadCase{"[bench]\nid = \"lab\"\n", "'lab' is reserved for what is registered lab-wide"}));
