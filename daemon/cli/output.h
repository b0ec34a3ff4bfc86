// Output helpers shared by CLI commands: device tables, specimen CSV import, report and batch files.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace metabench::cli {

void printDevices(const nlohmann::json& devices);
// Reads a specimen CSV into specimen request bodies. Columns label,type,model,material,printer,batch,notes
// are fields; every other column is a numeric parameter. Throws CliError naming the file, line and column.
std::vector<nlohmann::json> readSpecimenCsv(const std::string& path);
// The thesis's 75-spring sweep as specimen request bodies (labels SW-<angle>-<length>-<strength>).
std::vector<nlohmann::json> thesisSweepSpecimens(const std::string& batch);
// Renders a run's report (SVG or PNG by extension) from /runs/{id}/report-data. Throws CliError.
void writeRunReport(const nlohmann::json& report_data, const std::string& path);
// Writes the batch table (Markdown, CSV) and the parameter-grid picture; returns the file names.
nlohmann::json writeBatchReport(const nlohmann::json& entries, const std::string& dir);

}  // namespace metabench::cli
