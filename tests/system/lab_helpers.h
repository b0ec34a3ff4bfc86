// Helpers of the lab tests (test_lab.cpp, test_lab_pull.cpp): one throwaway PostgreSQL server per test
// binary, and simulated benches with [bench] id and [lab].
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "tests/fixtures/postgres_server.h"
#include "tests/system/daemon_process.h"

namespace metabench::testing {

// One server for the whole binary: initdb costs a second or two.
inline PostgresServer* server(std::string* why) {
  static std::unique_ptr<PostgresServer> s;
  static std::string failure;
  static bool tried = false;
  if (!tried) {
    tried = true;
    try {
      s = std::make_unique<PostgresServer>("lab", &testFailed);
    } catch (const std::exception& e) {
      failure = e.what();
    }
  }
  if (s && !s->running()) s->start();
  *why = failure;
  return s.get();
}

#define REQUIRE_SERVER(var)                 \
  std::string why_##var;                    \
  PostgresServer* var = server(&why_##var); \
  if (!var) GTEST_SKIP() << "no PostgreSQL 15 server for the lab tests: " << why_##var

inline std::string cliPath() {
  return METABENCH_CLI_PATH;
}

// The simulated bench with [bench] id and a [lab] table of `lab_keys` (TOML lines).
inline std::string labConfigWithKeys(const std::string& time, const std::string& id,
                                     const std::string& lab_keys) {
  std::string config = simConfig(time);
  const std::string name = "name = \"simulated bench\"";
  config.replace(config.find(name), name.size(),
                 "name = \"simulated bench " + id + "\"\nid = \"" + id + "\"");
  const std::string api = "[api]";
  config.replace(config.find(api), api.size(), "[lab]\n" + lab_keys + "\n\n[api]");
  return config;
}

// The simulated bench with [bench] id and [lab] pointing at `url`.
inline std::string labConfig(const std::string& time, const std::string& id, const std::string& url,
                             const std::string& samples, const std::string& push_interval_s = "0.2") {
  return labConfigWithKeys(
      time, id, "url = \"" + url + "\"\nsamples = \"" + samples + "\"\npush_interval_s = " + push_interval_s);
}

struct LabBench {
  TestDir dir;  // declared first: it goes last, after the daemon
  std::string db;
  std::unique_ptr<DaemonProcess> daemon;
};

// push_interval_s "3600": the bench pushes and pulls only when `lab push` asks it to.
inline LabBench startLabBench(const std::string& name, const std::string& time, const std::string& id,
                              const std::string& url, const std::string& samples = "all",
                              const std::string& push_interval_s = "0.2") {
  LabBench b;
  b.dir = tempDir(name);
  b.db = (b.dir / "bench.db").string();
  writeFile(b.dir / "bench.toml", labConfig(time, id, url, samples, push_interval_s));
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  return b;
}

inline int addSpring(DaemonProcess& d, const std::string& label, const std::string& batch) {
  auto add = d.cli("specimen add --type bistable_spring --label " + label + " --material PLA --batch " +
                   batch + " --json");
  EXPECT_EQ(add.exit_code, 0) << add.out;
  return nlohmann::json::parse(add.out)["id"];
}

inline std::int64_t pgCount(PostgresServer& pg, const std::string& db, const std::string& sql) {
  const std::string out = pg.psql(db, sql);
  try {
    return std::stoll(out);
  } catch (const std::exception&) {
    ADD_FAILURE() << "psql: " << out;
    return -1;
  }
}

}  // namespace metabench::testing
