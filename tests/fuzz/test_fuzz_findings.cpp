// Regression tests for inputs the fuzz targets found (the config and mechanism findings are tested with their
// areas: tests/unit/test_config.cpp, tests/mechanism/test_mechanism_file.cpp).
#include <string>

#include <gtest/gtest.h>

#include "daemon/request_body.h"
#include "daemon/specimen_import.h"

namespace metabench::daemon {
namespace {

// fuzz_specimen_csv: std::stod reads "nan" and "inf", so a CSV reader built on it took them as parameters.
TEST(FuzzFindings, SpecimenCsvRefusesNonFiniteParameters) {
  for (const std::string value : {"nan", "inf", "-inf", "NAN", "infinity"}) {
    SCOPED_TRACE(value);
    try {
      parseSpecimenCsv("label,thickness_mm\nA-1,0.2\nA-2," + value + "\n", "batch.csv");
      FAIL() << "accepted " << value;
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), 422);
      std::string what = e.what();
      EXPECT_NE(what.find("batch.csv:3"), std::string::npos) << what;
      EXPECT_NE(what.find("thickness_mm"), std::string::npos) << what;
    }
  }
  const auto rows = parseSpecimenCsv("label,thickness_mm\nA-1,2e-1\n", "ok.csv");
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_DOUBLE_EQ(rows[0].params.at("thickness_mm"), 0.2);
}

}  // namespace
}  // namespace metabench::daemon
