// Request-body checks shared by the service and the fuzz target.
#include "daemon/request_body.h"

#include "sim/spring/spring_model.h"

namespace metabench::daemon {

std::string stringField(const nlohmann::json& body, const char* key, const std::string& fallback) {
  if (!body.contains(key)) return fallback;
  if (!body[key].is_string())
    throw ApiError(400, "bad-request", std::string("'") + key + "' must be a string");
  return body[key].get<std::string>();
}

sim::ParamValues numberMap(const nlohmann::json& body, const char* key) {
  sim::ParamValues out;
  if (!body.contains(key)) return out;
  if (!body[key].is_object())
    throw ApiError(400, "bad-request", std::string("'") + key + "' must be an object");
  for (const auto& [k, v] : body[key].items()) {
    if (v.is_boolean()) {
      out[k] = v.get<bool>() ? 1.0 : 0.0;
    } else if (v.is_number()) {
      out[k] = v.get<double>();
    } else {
      throw ApiError(400, "bad-request", "parameter '" + k + "' must be a number");
    }
  }
  return out;
}

RunRequest parseRunRequest(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
  RunRequest r;
  r.method = stringField(body, "method", "");
  if (body.contains("specimen") && body["specimen"].is_string() &&
      !body["specimen"].get<std::string>().empty()) {
    r.specimen_label = body["specimen"].get<std::string>();
  } else if (!body.contains("specimen") || !body["specimen"].is_number_integer()) {
    throw ApiError(400, "bad-request", "'specimen' must be a specimen id or label");
  } else {
    r.specimen = body["specimen"].get<std::int64_t>();
  }
  if (body.contains("params") && body["params"].is_object()) {
    // Words are passed on to the method; everything else must be a number.
    nlohmann::json numbers = nlohmann::json::object();
    for (const auto& [k, v] : body["params"].items()) {
      if (v.is_string()) {
        r.words[k] = v.get<std::string>();
      } else {
        numbers[k] = v;
      }
    }
    r.params = numberMap(nlohmann::json{{"params", numbers}}, "params");
  } else {
    r.params = numberMap(body, "params");
  }
  if (body.contains("calibration")) {
    const auto& c = body["calibration"];
    if (c.is_string() && c.get<std::string>() == "none") {
      r.nominal = true;
    } else if (c.is_number_integer() && c.get<std::int64_t>() > 0) {
      r.calibration = c.get<std::int64_t>();
    } else {
      throw ApiError(400, "bad-request", "'calibration' must be a calibration id or \"none\"");
    }
  }
  if (body.contains("override_cert")) {
    const auto& o = body["override_cert"];
    if (!o.is_string() || o.get<std::string>().find_first_not_of(" \t") == std::string::npos)
      throw ApiError(422, "bad-input", "override_cert: the reason for running without a valid certificate");
    r.override_cert = o.get<std::string>();
  }
  return r;
}

}  // namespace metabench::daemon
