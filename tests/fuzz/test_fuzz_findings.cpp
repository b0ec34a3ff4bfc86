// Regression tests for inputs the fuzz targets found (the config and mechanism findings are tested with their
// areas: tests/unit/test_config.cpp, tests/mechanism/test_mechanism_file.cpp).
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "daemon/cli/client.h"
#include "daemon/cli/output.h"

namespace metabench::cli {
namespace {

std::string writeCsv(const std::string& name, const std::string& text) {
  const std::string path = testing::TempDir() + "/" + name;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  EXPECT_NE(f, nullptr);
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
  return path;
}

// fuzz_specimen_csv: std::stod reads "nan" and "inf", so they became parameters (sent as JSON null).
TEST(FuzzFindings, SpecimenCsvRefusesNonFiniteParameters) {
  for (const std::string value : {"nan", "inf", "-inf", "NAN", "infinity"}) {
    SCOPED_TRACE(value);
    const std::string path = writeCsv("nonfinite.csv", "label,thickness_mm\nA-1,0.2\nA-2," + value + "\n");
    try {
      readSpecimenCsv(path);
      FAIL() << "accepted " << value;
    } catch (const CliError& e) {
      EXPECT_EQ(e.exitCode(), 2);
      EXPECT_EQ(std::string(e.what()),
                path + ":3: column 'thickness_mm': '" + value + "' is not a finite number");
    }
  }
  const auto rows = readSpecimenCsv(writeCsv("finite.csv", "label,thickness_mm\nA-1,2e-1\n"));
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_DOUBLE_EQ(rows[0]["params"]["thickness_mm"].get<double>(), 0.2);
}

}  // namespace
}  // namespace metabench::cli
