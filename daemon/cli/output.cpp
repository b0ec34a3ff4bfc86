// Device tables.
#include "daemon/cli/output.h"

#include <iomanip>
#include <iostream>
#include <sstream>

namespace metabench::cli {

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
    if (d.contains("position_mm")) details << ", at " << d["position_mm"].get<double>() << " mm";
    if (d.contains("force_n")) details << ", reads " << d["force_n"].get<double>() << " N";
    if (d.contains("fault") && !d["fault"].get<std::string>().empty()) {
      details << "  FAULT: " << d["fault"].get<std::string>();
    } else if (!d["last_error"].get<std::string>().empty()) {
      details << "  last error: " << d["last_error"].get<std::string>();
    }
    std::cout << std::left << std::setw(10) << d["role"].get<std::string>() << std::setw(18)
              << d["driver"].get<std::string>() << std::setw(14) << d["kind"].get<std::string>()
              << std::setw(9)
              << (d.contains("fault") && !d["fault"].get<std::string>().empty() &&
                          d["state"].get<std::string>() == "ready"
                      ? std::string("fault")
                      : d["state"].get<std::string>())
              << details.str() << "\n";
  }
}

}  // namespace metabench::cli
