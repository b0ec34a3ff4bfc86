// Calibration certificates of the bench's instruments (README "Instrument certificates"): the checked record,
// and the rule that decides whether a run may go ahead on a gauge under the certificates stored for it.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace metabench::daemon {

struct Certificate {
  std::string certificate;  // its number, as the lab wrote it
  std::string device;       // the bench role it was added for
  std::string serial;       // the instrument's serial number: the key
  std::string issued, due;  // YYYY-MM-DD; valid through `due`
  std::string standard;     // iso7500-1, iso376
  std::string cls;          // the standard's class
  double range_min_n = 0, range_max_n = 0;
  std::string lab;

  nlohmann::json toJson() const;
};

// The standards a certificate may name, each with its classes (README "Instrument certificates").
struct CertificateStandard {
  const char* name;
  const char* title;
  std::vector<const char*> classes;
};
const std::vector<CertificateStandard>& certificateStandards();

// True for a valid calendar date written YYYY-MM-DD.
bool isIsoDate(const std::string& text);
// Today's date (UTC) as YYYY-MM-DD.
std::string todayIso();

// Reads a POST /instrument-certificates body: {"device", "id", "issued", "due", "standard", "class",
// "range_n": [min, max], "lab"?}. The device's serial is not read here. Throws ApiError 422 (code
// bad-input) naming the field for a missing or malformed value, an unknown standard or class, a range with
// min >= max or a negative end, or a due date before the issue date.
Certificate parseCertificateBody(const nlohmann::json& body);

// What the certificate rule says about a run on one gauge.
struct CertificateVerdict {
  std::optional<Certificate> used;    // the certificate the run is made under (the newest due date)
  std::string refusal;                // why the run may not go ahead without an override; empty: it may
  std::vector<std::string> warnings;  // e.g. the run's force limit beyond the certified range
};
// `certificates`: those stored for the gauge's serial. Refused when the newest has expired (due before
// `today`), or when there is none and `required`. A gauge without a serial number has no certificate.
CertificateVerdict judgeCertificates(const std::string& device, const std::string& serial,
                                     const std::vector<Certificate>& certificates, const std::string& today,
                                     bool required, double max_force_n);

}  // namespace metabench::daemon
