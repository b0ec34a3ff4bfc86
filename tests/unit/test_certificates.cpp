// Instrument certificates: the checked record (every bad field named) and the rule for a run on a gauge.
#include <gtest/gtest.h>

#include "daemon/certificates.h"
#include "daemon/request_body.h"

using namespace metabench::daemon;
using nlohmann::json;

namespace {

json goodBody() {
  return {{"device", "gauge"},       {"id", "CAL-2026-017"}, {"issued", "2026-01-15"}, {"due", "2027-01-15"},
          {"standard", "iso7500-1"}, {"class", "1"},         {"range_n", {0.5, 50.0}}, {"lab", "Lab A"}};
}

Certificate cert(const std::string& id, const std::string& due, double max_n = 50) {
  Certificate c;
  c.certificate = id;
  c.device = "gauge";
  c.serial = "SN-1";
  c.issued = "2020-01-01";
  c.due = due;
  c.standard = "iso7500-1";
  c.cls = "1";
  c.range_min_n = 0.5;
  c.range_max_n = max_n;
  return c;
}

}  // namespace

TEST(Certificates, ReadsAGoodBody) {
  Certificate c = parseCertificateBody(goodBody());
  EXPECT_EQ(c.certificate, "CAL-2026-017");
  EXPECT_EQ(c.device, "gauge");
  EXPECT_EQ(c.due, "2027-01-15");
  EXPECT_EQ(c.cls, "1");
  EXPECT_DOUBLE_EQ(c.range_min_n, 0.5);
  EXPECT_DOUBLE_EQ(c.range_max_n, 50.0);
  EXPECT_EQ(c.lab, "Lab A");
  json iso376 = goodBody();
  iso376["standard"] = "iso376";
  iso376["class"] = "00";
  EXPECT_EQ(parseCertificateBody(iso376).cls, "00");
}

TEST(Certificates, BadFieldsAreRefusedNamingTheField) {
  struct Case {
    const char* field;
    json value;  // null: the field left out
  };
  const Case cases[] = {
      {"device", nullptr},       {"id", ""},
      {"issued", "2026-13-01"},  {"issued", "15.01.2026"},
      {"issued", "2026-02-30"},  {"due", "2027-1-15"},
      {"due", "2025-12-31"},  // before the issue date
      {"standard", "iso9999"},   {"class", "4"},
      {"class", "00"},  // an ISO 376 class, not ISO 7500-1's
      {"range_n", {50.0, 0.5}},  {"range_n", {5.0, 5.0}},
      {"range_n", {-1.0, 50.0}}, {"range_n", "0.5:50"},
      {"range_n", {1.0}},        {"lab", 3},
  };
  for (const auto& c : cases) {
    json body = goodBody();
    if (c.value.is_null()) {
      body.erase(c.field);
    } else {
      body[c.field] = c.value;
    }
    SCOPED_TRACE(std::string(c.field) + " = " + c.value.dump());
    try {
      parseCertificateBody(body);
      ADD_FAILURE() << "accepted";
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), 422);
      EXPECT_EQ(e.code(), "bad-input");
      EXPECT_EQ(std::string(e.what()).rfind(std::string(c.field) + ":", 0), 0u) << e.what();
    }
  }
}

TEST(Certificates, CalendarDates) {
  EXPECT_TRUE(isIsoDate("2024-02-29"));
  EXPECT_FALSE(isIsoDate("2023-02-29"));
  EXPECT_FALSE(isIsoDate("2100-02-29"));
  EXPECT_TRUE(isIsoDate("2000-02-29"));
  EXPECT_FALSE(isIsoDate("2026-04-31"));
  EXPECT_FALSE(isIsoDate("2026-00-10"));
  EXPECT_FALSE(isIsoDate("2026-01-1x"));
  EXPECT_TRUE(isIsoDate(todayIso()));
}

TEST(Certificates, RunRuleRefusesExpiredAndMissingWhenRequired) {
  // Valid through its due date.
  auto ok = judgeCertificates("gauge", "SN-1", {cert("A", "2026-06-30")}, "2026-06-30", true, 40);
  EXPECT_TRUE(ok.refusal.empty()) << ok.refusal;
  ASSERT_TRUE(ok.used);
  EXPECT_EQ(ok.used->certificate, "A");
  EXPECT_TRUE(ok.warnings.empty());

  // Expired: refused whether the bench requires a certificate or not, naming device, certificate and date.
  for (bool required : {true, false}) {
    auto v = judgeCertificates("gauge", "SN-1", {cert("A", "2026-06-30")}, "2026-07-01", required, 40);
    EXPECT_NE(v.refusal.find("'gauge'"), std::string::npos) << v.refusal;
    EXPECT_NE(v.refusal.find("certificate A"), std::string::npos) << v.refusal;
    EXPECT_NE(v.refusal.find("2026-06-30"), std::string::npos) << v.refusal;
  }

  // The newest due date counts: a renewed certificate replaces the expired one.
  auto renewed = judgeCertificates("gauge", "SN-1", {cert("A", "2025-06-30"), cert("B", "2026-06-30")},
                                   "2026-01-01", true, 40);
  EXPECT_TRUE(renewed.refusal.empty());
  EXPECT_EQ(renewed.used->certificate, "B");

  // None: refused only when required.
  EXPECT_FALSE(judgeCertificates("gauge", "SN-1", {}, "2026-01-01", true, 40).refusal.empty());
  EXPECT_TRUE(judgeCertificates("gauge", "SN-1", {}, "2026-01-01", false, 40).refusal.empty());
  auto no_serial = judgeCertificates("gauge", "", {}, "2026-01-01", true, 40);
  EXPECT_NE(no_serial.refusal.find("serial"), std::string::npos) << no_serial.refusal;
}

TEST(Certificates, ForceLimitBeyondTheCertifiedRangeIsAWarning) {
  auto v = judgeCertificates("gauge", "SN-1", {cert("A", "2030-01-01", 20)}, "2026-01-01", true, 45);
  EXPECT_TRUE(v.refusal.empty());
  ASSERT_EQ(v.warnings.size(), 1u);
  EXPECT_NE(v.warnings[0].find("45 N"), std::string::npos) << v.warnings[0];
  EXPECT_TRUE(judgeCertificates("gauge", "SN-1", {cert("A", "2030-01-01", 50)}, "2026-01-01", true, 45)
                  .warnings.empty());
}
