// libFuzzer target: the API request bodies of POST /specimens, POST /specimens/import (JSON rows) and
// POST /runs, parsed as the API does (nlohmann::json) and checked by the service's request checks
// (daemon/specimen_import.h, daemon/request_body.h).
// Invariants: only ApiError escapes, with a 4xx status; an accepted specimen has finite parameters within
// their specs' ranges and a model with finite forces over its stroke.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include <nlohmann/json.hpp>

#include "daemon/request_body.h"
#include "daemon/specimen_import.h"
#include "sim/spring/spring_model.h"

namespace {

void checkStatus(const metabench::daemon::ApiError& e) {
  if (e.status() < 400 || e.status() > 499 || e.code().empty()) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  nlohmann::json body;
  try {
    body = nlohmann::json::parse(reinterpret_cast<const char*>(data),
                                 reinterpret_cast<const char*>(data) + size);
  } catch (const nlohmann::json::exception&) {
    return 0;  // the API answers 400 bad-json
  }
  using namespace metabench::daemon;
  auto checkAccepted = [](const SpecimenFields& r) {
    for (const auto& spec : metabench::sim::springParamSpecs(r.model)) {
      auto it = r.params.find(spec.name);
      if (it == r.params.end() || !std::isfinite(it->second) || it->second < spec.min ||
          it->second > spec.max)
        std::abort();
    }
    // The model an accepted specimen predicts with gives finite forces over its stroke.
    auto model = metabench::sim::makeSpringModel(r.model, r.params);
    const double travel = model->travelMm();
    if (!std::isfinite(travel) || travel <= 0) std::abort();
    metabench::sim::SpringState state;
    for (int k = 0; k <= 20; ++k)
      if (!std::isfinite(model->forceN(travel * k / 20, state))) std::abort();
  };
  try {
    checkAccepted(checkSpecimen(body));
  } catch (const ApiError& e) {
    checkStatus(e);
  }
  try {
    for (const auto& r : checkSpecimenRows(body)) checkAccepted(r);
  } catch (const ApiError& e) {
    checkStatus(e);
  }
  try {
    RunRequest r = parseRunRequest(body);
    for (const auto& [key, value] : r.params)
      if (!std::isfinite(value)) std::abort();
  } catch (const ApiError& e) {
    checkStatus(e);
  }
  return 0;
}
