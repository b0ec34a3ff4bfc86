// Editing a specimen's descriptive fields after it was registered (daemon/service.h, editSpecimen).
#include <string>

#include "daemon/service.h"

namespace metabench::daemon {

namespace {

// The fields an edit may change: what describes the print, not what runs were planned and predicted with.
constexpr const char* kEditableFields[] = {"notes", "batch", "material", "printer"};

}  // namespace

nlohmann::json Service::editSpecimen(std::int64_t id, const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "the body must be a JSON object");
  std::string names;
  for (const char* f : kEditableFields) names += (names.empty() ? "" : ", ") + std::string(f);
  for (const auto& [key, value] : body.items()) {
    bool known = false;
    for (const char* f : kEditableFields) known = known || key == f;
    if (!known)
      throw ApiError(400, "unknown-key",
                     "a specimen's '" + key + "' cannot be edited (editable: " + names +
                         "); register the print again for another geometry, type or model");
    if (!value.is_string()) throw ApiError(400, "bad-request", "'" + key + "' must be a string");
  }
  if (body.empty()) throw ApiError(400, "bad-request", "nothing to change: give one of " + names);
  const auto current = getSpecimen(id);  // 404 for an unknown id
  if (current["origin"].is_object())
    throw ApiError(409, "not-owner",
                   "specimen " + std::to_string(id) + " was registered on bench '" +
                       current["origin"]["bench"].get<std::string>() + "' (its specimen " +
                       current["origin"]["local_id"].dump() +
                       "): edit it there, and this bench's copy follows at its next pull");
  request([id, body](sqlite3* db) {
    for (const auto& [key, value] : body.items()) {
      // `key` is one of kEditableFields (checked above), never the caller's text.
      Statement u(db, ("UPDATE specimens SET " + key + "=? WHERE id=? AND origin_bench IS NULL").c_str());
      u.bind(1, value.get<std::string>()).bind(2, id);
      u.step();
    }
    return nlohmann::json();
  });
  return getSpecimen(id);
}

}  // namespace metabench::daemon
