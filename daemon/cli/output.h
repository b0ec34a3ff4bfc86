// Output helpers shared by CLI commands: device tables, the thesis sweep specimens, report and batch files.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace metabench::cli {

void printDevices(const nlohmann::json& devices);
// The thesis's 75-spring sweep as specimen request bodies (labels SW-<angle>-<length>-<strength>).
std::vector<nlohmann::json> thesisSweepSpecimens(const std::string& batch);
// Renders a run's report (SVG or PNG by extension) from /runs/{id}/report-data. Throws CliError.
void writeRunReport(const nlohmann::json& report_data, const std::string& path);
// Writes the batch table (Markdown, CSV) and its picture (springs: the parameter grid; fold rows: fold forces
// measured over predicted); returns the file names.
nlohmann::json writeBatchReport(const std::string& method, const nlohmann::json& entries,
                                const std::string& dir);

}  // namespace metabench::cli
