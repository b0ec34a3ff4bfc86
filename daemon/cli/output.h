// Output helpers shared by CLI commands: device tables, the thesis sweep specimens, report and batch files.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace metabench::cli {

void printDevices(const nlohmann::json& devices);
// The thesis's 75-spring sweep as specimen request bodies (labels SW-<angle>-<length>-<strength>).
std::vector<nlohmann::json> thesisSweepSpecimens(const std::string& batch);
// Renders a run's report (SVG or PNG by extension) from /runs/{id}/report-data. Throws CliError.
void writeRunReport(const nlohmann::json& report_data, const std::string& path);
// Renders a calibration's report (SVG or PNG by extension) from /calibrations/{id}/report-data. Throws
// CliError (exit 2 for a file that cannot be written).
void writeCalibrationReportFile(const nlohmann::json& report_data, const std::string& path);
// The same picture as an SVG document (the dashboard's run page shows it). Throws CliError.
std::string runReportSvg(const nlohmann::json& report_data);
// Writes the batch table (Markdown, CSV) and its picture (springs: the parameter grid; fold rows: fold forces
// measured over predicted); returns the file names.
nlohmann::json writeBatchReport(const std::string& method, const nlohmann::json& entries,
                                const std::string& dir);

// "3,5-9" -> [3, 5, 6, 7, 8, 9]; throws CliError (exit 2) naming the bad part.
std::vector<std::int64_t> parseRunList(const std::string& text, const std::string& option);
// What `show` and the report footers say about a run's instrument certificates: "certificate CAL-1 (gauge,
// serial S, iso7500-1 class 1, due 2027-01-31)" for each, "no instrument certificate (gauge, serial S)" for
// a device without one, then "certificate override: REASON" when one was given. "" for a run stored before
// certificates were recorded.
std::string certificateText(const nlohmann::json& run, const std::string& separator = "; ");

// "--calibration 4" -> 4, "none" -> "none"; throws CliError (exit 2).
nlohmann::json calibrationArgument(const std::string& text);

}  // namespace metabench::cli
