// The CLI's token search (README "Command line"): the first readable file of the candidates, in order.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "daemon/cli/client.h"
#include "tests/fixtures/test_dir.h"

using metabench::cli::kServiceTokenFile;
using metabench::cli::readFirstToken;

namespace {

std::filesystem::path scratch(const char* name) {
  static const metabench::testing::TestDir dir("token");
  auto p = dir / name;
  std::filesystem::remove(p);
  return p;
}

void write(const std::filesystem::path& p, const std::string& text) {
  std::ofstream(p) << text;
}

}  // namespace

TEST(CliToken, TakesTheFirstReadableFileInOrder) {
  auto reported = scratch("reported.token");
  auto service = scratch("service.token");
  write(reported, "aaaa\n");
  write(service, "bbbb\n");
  auto [token, path] = readFirstToken({reported.string(), service.string()});
  EXPECT_EQ(token, "aaaa");
  EXPECT_EQ(path, reported.string());
}

TEST(CliToken, FallsBackWhenAFileIsMissingEmptyOrUnnamed) {
  auto missing = scratch("missing.token");
  auto empty = scratch("empty.token");
  auto service = scratch("service2.token");
  write(empty, "");
  write(service, "cccc\n");
  auto [token, path] = readFirstToken({"", missing.string(), empty.string(), service.string()});
  EXPECT_EQ(token, "cccc");
  EXPECT_EQ(path, service.string());
  auto none = readFirstToken({missing.string(), empty.string()});
  EXPECT_TRUE(none.first.empty());
  EXPECT_TRUE(none.second.empty());
}

TEST(CliToken, ServiceTokenIsInTheUnitsStateDirectory) {
  // config/systemd/metabenchd.service: StateDirectory=metabench, --token-file %S/metabench/token.
  EXPECT_STREQ(kServiceTokenFile, "/var/lib/metabench/token");
}
