// Checks of API request bodies that need neither storage nor the bench, so that they can be tested and fuzzed
// on their own (tests/fuzz/fuzz_api_body.cpp). The service calls them before it touches the database.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "sim/params.h"

namespace metabench::daemon {

class ApiError : public std::runtime_error {
 public:
  ApiError(int status, std::string code, const std::string& message)
      : std::runtime_error(message), status_(status), code_(std::move(code)) {}
  int status() const { return status_; }
  const std::string& code() const { return code_; }

 private:
  int status_;
  std::string code_;
};

// A string field of an object body, `fallback` when absent; throws ApiError 400 for a non-string.
std::string stringField(const nlohmann::json& body, const char* key, const std::string& fallback);
// An object of numbers (booleans count as 1/0); empty when absent; throws ApiError 400 otherwise.
sim::ParamValues numberMap(const nlohmann::json& body, const char* key);

// POST /specimens and imports are checked in daemon/specimen_import.h.

// POST /runs, its shape: the method is looked up and the parameters checked by the service.
struct RunRequest {
  std::string method;
  std::int64_t specimen = 0;
  std::string specimen_label;  // "specimen" given as a label (then `specimen` is 0)
  sim::ParamValues params;
  std::map<std::string, std::string> words;  // parameters given as words (e.g. raw_every: "log")
  // "calibration": a calibration id to predict with, or "none" for the nominal model; absent: the active
  // calibration of the specimen's most specific scope.
  std::optional<std::int64_t> calibration;
  bool nominal = false;
  // "override_cert": why the run may go ahead without a valid instrument certificate; empty: it may not.
  std::string override_cert;
};
// Throws ApiError 400.
RunRequest parseRunRequest(const nlohmann::json& body);

}  // namespace metabench::daemon
