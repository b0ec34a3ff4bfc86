// The bench config: which devices the bench has (driver + options), safety limits, time base, API settings.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <string>

#include "config/section.h"

namespace metabench::config {

// One configured device: its role name (e.g. "gauge"), the driver that serves it and the driver's own
// options. The driver's factory reads `options` into its own typed struct; keys it does not read are errors.
struct DeviceSpec {
  std::string role;
  std::string driver;
  std::shared_ptr<Section> options;
};

enum class TimeBase { kReal, kSimulated };

struct SafetyConfig {
  double watchdog_ms = 250;       // a sampler silent this long trips the e-stop
  double max_force_n = 0;         // bench-wide hard force limit; 0 = the gauge capacity
  double contact_force_n = 0.05;  // force that counts as contact during approach
  double travel_margin_mm = 0.0;  // kept clear of the stage's travel limits
  // Worst case the dry run allows: the force a limit can be overshot by (travel between two checked
  // readings plus the stop distance, times the predicted stiffness), in percent of the run's force limit.
  double overshoot_margin_pct = 10;
  // The stage's stopping behaviour where its driver does not report it (TravelLimits::stop_*).
  double stop_decel_mm_s2 = 500;
  double stop_latency_ms = 20;
  double max_reading_age_ms = 100;  // a reading older than this when checked trips (stale data)
  double jog_speed_mm_s = 1;        // fastest jog / retract / home approach
  double jog_force_n = 2;           // a jog towards the specimen stops at this |force|
  // A run on a gauge without a calibration certificate is refused (an expired one always is).
  bool require_certificate = false;
};

struct ApiConfig {
  std::string listen = "127.0.0.1:18080";
  std::string host = "127.0.0.1";  // `listen` split; checked when the config is read
  int port = 18080;
  std::string token_file;  // default: <db>.token beside the database
};

// [lab]: replication to the lab's PostgreSQL database (README "Many benches"). The password is never in
// the config: libpq finds it in PGPASSFILE / ~/.pgpass, or in `password_file` (a pgpass-format file).
struct LabConfig {
  std::string url;            // postgresql://USER@HOST:PORT/DB (no password)
  std::string password_file;  // optional; handed to libpq as its passfile
  enum class Samples { kSummary, kAll } samples = Samples::kSummary;  // raw samples replicated or not
  double push_interval_s = 1.0;    // how often the replicator looks for new rows
  double connect_timeout_s = 5.0;  // libpq connect_timeout
  // The longest any statement on the lab connection may take, lock waits included (the server cancels it):
  // a table another session holds locked cannot hold the replicator for ever.
  double statement_timeout_s = 30.0;
};

// Checks a lab URL: a postgresql:// or postgres:// URL without a password in it. Throws
// std::invalid_argument saying what is wrong.
void checkLabUrl(const std::string& url);
// A bench id: 1..63 characters of [a-z0-9._-], starting with a letter or digit. Throws std::invalid_argument.
void checkBenchId(const std::string& id);

// Splits "HOST:PORT" ("[::1]:PORT" for IPv6; port 0..65535, 0 = any free port). Throws
// std::invalid_argument with a message that says what is wrong.
std::pair<std::string, int> parseListen(const std::string& text);

struct BenchConfig {
  std::string file;
  std::string name = "bench";
  std::string id;  // [bench] id: unique in the lab; required with [lab]
  TimeBase time = TimeBase::kReal;
  double sample_rate_hz = 1000;          // gauge/stage sampling during runs
  double frame_compliance_mm_per_n = 0;  // load-frame compliance, subtracted from stage position
  // Interrupted runs that can be resumed (durability cycling) are resumed by the daemon at start.
  bool resume_interrupted = false;
  SafetyConfig safety;
  ApiConfig api;
  std::optional<LabConfig> lab;               // absent: no replication
  std::map<std::string, DeviceSpec> devices;  // by role
  std::shared_ptr<Section> world;             // [world]: the simulated lab (sim drivers only); may be null
  std::shared_ptr<Section> root;              // kept for finish() once the drivers have read their options
};

// Parses the bench-level keys. Device options are read later by the driver registry; call
// `root->finish()` after that to reject unknown keys. Throws ConfigError.
BenchConfig parseBenchConfig(const std::shared_ptr<Section>& root);
BenchConfig loadBenchConfig(const std::string& path);

}  // namespace metabench::config
