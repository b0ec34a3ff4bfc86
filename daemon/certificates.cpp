// Instrument certificates: the checked record, the run rule, and their storage (README "Instrument
// certificates").
#include "daemon/certificates.h"

#include <sqlite3.h>

#include <cmath>
#include <ctime>

#include <spdlog/fmt/fmt.h>

#include "daemon/request_body.h"
#include "daemon/service.h"

namespace metabench::daemon {

nlohmann::json Certificate::toJson() const {
  return {{"id", certificate}, {"device", device},
          {"serial", serial},  {"issued", issued},
          {"due", due},        {"standard", standard},
          {"class", cls},      {"range_n", {range_min_n, range_max_n}},
          {"lab", lab}};
}

const std::vector<CertificateStandard>& certificateStandards() {
  static const std::vector<CertificateStandard> table = {
      {"iso7500-1", "ISO 7500-1 (force-measuring system of a testing machine)", {"0.5", "1", "2", "3"}},
      {"iso376", "ISO 376 (force-proving instrument)", {"00", "0.5", "1", "2"}},
  };
  return table;
}

bool isIsoDate(const std::string& text) {
  if (text.size() != 10 || text[4] != '-' || text[7] != '-') return false;
  for (int i : {0, 1, 2, 3, 5, 6, 8, 9})
    if (text[i] < '0' || text[i] > '9') return false;
  const int year = std::stoi(text.substr(0, 4)), month = std::stoi(text.substr(5, 2)),
            day = std::stoi(text.substr(8, 2));
  if (year < 1900 || month < 1 || month > 12 || day < 1) return false;
  static const int kDays[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  const bool leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
  return day <= kDays[month - 1] + (month == 2 && leap ? 1 : 0);
}

std::string todayIso() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[16];
  std::strftime(buf, sizeof buf, "%Y-%m-%d", &tm);
  return buf;
}

namespace {

[[noreturn]] void bad(const std::string& field, const std::string& message) {
  throw ApiError(422, "bad-input", field + ": " + message);
}

std::string requiredText(const nlohmann::json& body, const char* field) {
  if (!body.contains(field)) bad(field, "is required");
  if (!body[field].is_string()) bad(field, "must be a string");
  std::string v = body[field].get<std::string>();
  if (v.empty()) bad(field, "must not be empty");
  return v;
}

}  // namespace

Certificate parseCertificateBody(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
  Certificate c;
  c.device = requiredText(body, "device");
  c.certificate = requiredText(body, "id");
  c.issued = requiredText(body, "issued");
  if (!isIsoDate(c.issued)) bad("issued", "'" + c.issued + "' is not a date YYYY-MM-DD");
  c.due = requiredText(body, "due");
  if (!isIsoDate(c.due)) bad("due", "'" + c.due + "' is not a date YYYY-MM-DD");
  if (c.due < c.issued) bad("due", c.due + " is before the issue date " + c.issued);
  c.standard = requiredText(body, "standard");
  const CertificateStandard* standard = nullptr;
  std::string names;
  for (const auto& s : certificateStandards()) {
    if (c.standard == s.name) standard = &s;
    names += (names.empty() ? "" : ", ") + std::string(s.name);
  }
  if (!standard) bad("standard", "unknown standard '" + c.standard + "' (known: " + names + ")");
  c.cls = requiredText(body, "class");
  std::string classes;
  bool known = false;
  for (const char* k : standard->classes) {
    known = known || c.cls == k;
    classes += (classes.empty() ? "" : ", ") + std::string(k);
  }
  if (!known) bad("class", "class '" + c.cls + "' is not one of " + c.standard + "'s (" + classes + ")");
  if (!body.contains("range_n")) bad("range_n", "is required");
  const auto& r = body["range_n"];
  if (!r.is_array() || r.size() != 2 || !r[0].is_number() || !r[1].is_number())
    bad("range_n", "must be [min, max] in N");
  c.range_min_n = r[0].get<double>();
  c.range_max_n = r[1].get<double>();
  if (!std::isfinite(c.range_min_n) || !std::isfinite(c.range_max_n)) bad("range_n", "must be finite");
  if (c.range_min_n < 0 || c.range_max_n < 0) bad("range_n", "a force range cannot be negative");
  if (c.range_min_n >= c.range_max_n)
    bad("range_n", fmt::format("min {:g} N must be below max {:g} N", c.range_min_n, c.range_max_n));
  if (body.contains("lab")) {
    if (!body["lab"].is_string()) bad("lab", "must be a string");
    c.lab = body["lab"].get<std::string>();
  }
  return c;
}

CertificateVerdict judgeCertificates(const std::string& device, const std::string& serial,
                                     const std::vector<Certificate>& certificates, const std::string& today,
                                     bool required, double max_force_n) {
  CertificateVerdict v;
  for (const auto& c : certificates) {
    if (!v.used || c.due > v.used->due) v.used = c;
  }
  if (!v.used) {
    if (required) {
      v.refusal =
          serial.empty()
              ? "device '" + device +
                    "' has no serial number, so no calibration certificate (set serial = \"...\" in "
                    "[devices." +
                    device + "] and add one), and [safety] require_certificate is on"
              : "device '" + device + "' (serial " + serial +
                    ") has no calibration certificate, and [safety] require_certificate is on; add one "
                    "with `metabench instrument cert add`";
    }
    return v;
  }
  const Certificate& c = *v.used;
  if (c.due < today) {
    v.refusal = "device '" + device + "' (serial " + serial + "): certificate " + c.certificate +
                " expired on " + c.due;
  }
  if (max_force_n > c.range_max_n) {
    v.warnings.push_back(
        fmt::format("the run's force limit {:g} N is beyond the range certificate {} covers "
                    "({:g} to {:g} N)",
                    max_force_n, c.certificate, c.range_min_n, c.range_max_n));
  }
  return v;
}

// ---- the service's side: storage and the check at submission ----

namespace {

std::vector<Certificate> certificatesFor(sqlite3* db, const std::string& serial) {
  std::vector<Certificate> out;
  Statement q(
      db,
      "SELECT certificate, device, serial, issued, due, standard, class, range_min_n, range_max_n, lab "
      "FROM instrument_certificates WHERE (?1 = '' OR serial = ?1) ORDER BY id");
  q.bind(1, serial);
  while (q.step()) {
    Certificate c;
    c.certificate = q.text(0);
    c.device = q.text(1);
    c.serial = q.text(2);
    c.issued = q.text(3);
    c.due = q.text(4);
    c.standard = q.text(5);
    c.cls = q.text(6);
    c.range_min_n = q.real(7);
    c.range_max_n = q.real(8);
    c.lab = q.text(9);
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace

nlohmann::json Service::addCertificate(const nlohmann::json& body) {
  Certificate c = parseCertificateBody(body);
  const auto& devices = bench_->devices();
  auto it = devices.find(c.device);
  if (it == devices.end()) {
    std::string names;
    for (const auto& [role, d] : devices) names += (names.empty() ? "" : ", ") + role;
    throw ApiError(422, "bad-input", "device: no device '" + c.device + "' on this bench (" + names + ")");
  }
  c.serial = it->second->serialNumber();
  if (c.serial.empty()) {
    throw ApiError(422, "bad-input",
                   "device: '" + c.device +
                       "' has no serial number (its protocol reports none); set serial = "
                       "\"...\" in [devices." +
                       c.device + "]");
  }
  const std::string driver = it->second->driver();
  request([c, driver](sqlite3* db) {
    Statement dup(db, "SELECT count(*) FROM instrument_certificates WHERE serial=? AND certificate=?");
    dup.bind(1, c.serial).bind(2, c.certificate);
    dup.step();
    if (dup.integer(0) > 0)
      throw ApiError(409, "conflict",
                     "certificate " + c.certificate + " of serial " + c.serial + " is stored already");
    Statement ins(
        db,
        "INSERT INTO instrument_certificates(serial, certificate, device, driver, issued, due, "
        "standard, class, range_min_n, range_max_n, lab, created_at) VALUES(?,?,?,?,?,?,?,?,?,?,?,?)");
    ins.bind(1, c.serial).bind(2, c.certificate).bind(3, c.device).bind(4, driver).bind(5, c.issued);
    ins.bind(6, c.due).bind(7, c.standard).bind(8, c.cls).bind(9, c.range_min_n).bind(10, c.range_max_n);
    ins.bind(11, c.lab).bind(12, nowIso());
    ins.step();
    return nlohmann::json();
  });
  nlohmann::json out = c.toJson();
  out["driver"] = driver;
  out["expired"] = c.due < todayIso();
  return out;
}

nlohmann::json Service::listCertificates() {
  auto all = storage_->read([](sqlite3* db) { return certificatesFor(db, ""); });
  const std::string today = todayIso();
  nlohmann::json out = nlohmann::json::array();
  for (const auto& c : all) {
    nlohmann::json j = c.toJson();
    j["expired"] = c.due < today;
    out.push_back(j);
  }
  return out;
}

nlohmann::json Service::checkCertificates(double max_force_n, const std::string& override_reason) {
  auto& gauge = bench_->gauge();
  const std::string serial = gauge.serialNumber();
  auto stored = serial.empty() ? std::vector<Certificate>{}
                               : storage_->read([&](sqlite3* db) { return certificatesFor(db, serial); });
  CertificateVerdict v = judgeCertificates(gauge.name(), serial, stored, todayIso(),
                                           bench_->config().safety.require_certificate, max_force_n);
  if (!v.refusal.empty() && override_reason.empty()) {
    throw ApiError(422, "certificate",
                   v.refusal + "; nothing was queued (give --override-cert \"reason\" to run anyway)");
  }
  nlohmann::json entry = {{"device", gauge.name()}, {"serial", serial}};
  if (v.used) entry.update(v.used->toJson());
  if (v.used) entry["expired"] = v.used->due < todayIso();
  nlohmann::json out = {
      {"certificates", nlohmann::json::array({entry})}, {"refusal", v.refusal}, {"warnings", v.warnings}};
  return out;
}

std::string Service::storedCertOverride(std::int64_t id) {
  return storage_->read([id](sqlite3* db) {
    Statement q(db, "SELECT cert_override FROM runs WHERE id=?");
    q.bind(1, id);
    return q.step() && !q.isNull(0) ? q.text(0) : std::string();
  });
}

}  // namespace metabench::daemon
