// Device tables and the specimen CSV reader.
#include "daemon/cli/output.h"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <set>
#include <sstream>

#include "daemon/cli/client.h"

namespace metabench::cli {

namespace {

std::vector<std::string> splitCsvLine(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cell += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cell += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.push_back(cell);
      cell.clear();
    } else if (c != '\r') {
      cell += c;
    }
  }
  out.push_back(cell);
  return out;
}

}  // namespace

void printDevices(const nlohmann::json& devices) {
  std::cout << std::left << std::setw(10) << "role" << std::setw(18) << "driver" << std::setw(14) << "kind"
            << std::setw(9) << "state"
            << "details\n";
  for (const auto& d : devices) {
    std::ostringstream details;
    if (d.contains("capacity_n")) details << "capacity " << d["capacity_n"].get<double>() << " N";
    if (d.contains("travel_mm")) {
      details << "travel " << d["travel_mm"][0].get<double>() << ".." << d["travel_mm"][1].get<double>()
              << " mm, max " << d["max_speed_mm_s"].get<double>() << " mm/s";
    }
    if (!d["last_error"].get<std::string>().empty())
      details << "  last error: " << d["last_error"].get<std::string>();
    std::cout << std::left << std::setw(10) << d["role"].get<std::string>() << std::setw(18)
              << d["driver"].get<std::string>() << std::setw(14) << d["kind"].get<std::string>()
              << std::setw(9) << d["state"].get<std::string>() << details.str() << "\n";
  }
}

std::vector<nlohmann::json> readSpecimenCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw CliError("cannot open '" + path + "'", 2);
  std::string line;
  if (!std::getline(in, line)) throw CliError(path + ": empty file (expected a header line)", 2);
  auto header = splitCsvLine(line);
  static const std::set<std::string> kFields = {"label",   "type",  "model", "material",
                                                "printer", "batch", "notes"};
  std::set<std::string> seen;
  for (const auto& h : header) {
    if (h.empty()) throw CliError(path + ":1: empty column name", 2);
    if (!seen.insert(h).second) throw CliError(path + ":1: column '" + h + "' appears twice", 2);
  }
  std::vector<nlohmann::json> rows;
  int number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    auto cells = splitCsvLine(line);
    if (cells.size() != header.size()) {
      throw CliError(path + ":" + std::to_string(number) + ": " + std::to_string(cells.size()) +
                         " cells, header has " + std::to_string(header.size()),
                     2);
    }
    nlohmann::json body{{"params", nlohmann::json::object()}};
    for (std::size_t i = 0; i < header.size(); ++i) {
      if (kFields.count(header[i])) {
        if (!cells[i].empty()) body[header[i]] = cells[i];
        continue;
      }
      if (cells[i].empty()) continue;
      try {
        std::size_t used = 0;
        double v = std::stod(cells[i], &used);
        // stod also reads "nan" and "inf", which no parameter can take (and JSON cannot carry)
        if (used != cells[i].size() || !std::isfinite(v)) throw std::invalid_argument(cells[i]);
        body["params"][header[i]] = v;
      } catch (const std::exception&) {
        throw CliError(path + ":" + std::to_string(number) + ": column '" + header[i] + "': '" + cells[i] +
                           "' is not a finite number",
                       2);
      }
    }
    rows.push_back(std::move(body));
  }
  // All rows are checked before anything is registered: a bad file registers nothing.
  return rows;
}

}  // namespace metabench::cli
