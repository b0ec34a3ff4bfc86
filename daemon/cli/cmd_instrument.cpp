// metabench instrument cert add|list: the calibration certificates of the bench's instruments (README
// "Instrument certificates").
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include <CLI/CLI.hpp>

#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"

namespace metabench::cli {

namespace {

// "0.5:50" -> [0.5, 50]; the daemon checks the order and the signs. Throws CliError (exit 2).
nlohmann::json rangeArgument(const std::string& text) {
  auto colon = text.find(':');
  auto number = [&](const std::string& part) {
    char* end = nullptr;
    double v = std::strtod(part.c_str(), &end);
    if (part.empty() || *end != '\0' || !std::isfinite(v))
      throw CliError("--range-n: '" + text + "' is not MIN:MAX in N (e.g. 0.5:50)", 2);
    return v;
  };
  if (colon == std::string::npos)
    throw CliError("--range-n: '" + text + "' is not MIN:MAX in N (e.g. 0.5:50)", 2);
  return nlohmann::json::array({number(text.substr(0, colon)), number(text.substr(colon + 1))});
}

std::string rangeText(const nlohmann::json& r) {
  std::ostringstream s;
  s << r[0].get<double>() << "-" << r[1].get<double>() << " N";
  return s.str();
}

}  // namespace

void registerInstrumentCommands(CLI::App& app, Context& ctx) {
  auto* instrument = app.add_subcommand("instrument", "the bench's instruments: calibration certificates");
  instrument->require_subcommand(1);
  auto* cert =
      instrument->add_subcommand("cert", "calibration certificates, keyed to the instrument's serial");
  cert->require_subcommand(1);

  auto* add = cert->add_subcommand("add", "store a calibration certificate of a bench device");
  struct Args {
    std::string device, id, issued, due, standard, cls, range, lab;
  };
  auto a = std::make_shared<Args>();
  add->add_option("--device", a->device, "the device's role in the bench config, e.g. gauge")->required();
  add->add_option("--id", a->id, "the certificate's number")->required();
  add->add_option("--issued", a->issued, "issue date, YYYY-MM-DD")->required();
  add->add_option("--due", a->due, "due date (valid through it), YYYY-MM-DD")->required();
  add->add_option("--standard", a->standard, "iso7500-1 or iso376")->required();
  add->add_option("--class", a->cls, "the standard's class (iso7500-1: 0.5, 1, 2, 3; iso376: 00, 0.5, 1, 2)")
      ->required();
  add->add_option("--range-n", a->range, "the certified force range MIN:MAX in N, e.g. 0.5:50")->required();
  add->add_option("--lab", a->lab, "the calibration laboratory");
  add->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  add->callback([&ctx, a] {
    guarded(ctx, [&] {
      nlohmann::json body{{"device", a->device},
                          {"id", a->id},
                          {"issued", a->issued},
                          {"due", a->due},
                          {"standard", a->standard},
                          {"class", a->cls},
                          {"range_n", rangeArgument(a->range)}};
      if (!a->lab.empty()) body["lab"] = a->lab;
      auto c = Client(ctx).post("/instrument-certificates", body);
      if (ctx.json) {
        std::cout << c.dump(2) << std::endl;
        return;
      }
      std::cout << "certificate " << c["id"].get<std::string>() << " stored for "
                << c["device"].get<std::string>() << " (serial " << c["serial"].get<std::string>()
                << "), due " << c["due"].get<std::string>() << (c.value("expired", false) ? " (expired)" : "")
                << "\n";
    });
  });

  auto* list = cert->add_subcommand("list", "every stored certificate, oldest first");
  list->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  list->callback([&ctx] {
    guarded(ctx, [&] {
      auto all = Client(ctx).get("/instrument-certificates");
      if (ctx.json) {
        std::cout << nlohmann::json{{"certificates", all}}.dump(2) << std::endl;
        return;
      }
      std::cout << std::left << std::setw(16) << "certificate" << std::setw(10) << "device" << std::setw(20)
                << "serial" << std::setw(11) << "standard" << std::setw(7) << "class" << std::setw(14)
                << "range" << std::setw(12) << "issued" << std::setw(20) << "due"
                << "lab\n";
      for (const auto& c : all) {
        std::cout << std::left << std::setw(16) << c["id"].get<std::string>() << std::setw(10)
                  << c["device"].get<std::string>() << std::setw(20) << c["serial"].get<std::string>()
                  << std::setw(11) << c["standard"].get<std::string>() << std::setw(7)
                  << c["class"].get<std::string>() << std::setw(14) << rangeText(c["range_n"])
                  << std::setw(12) << c["issued"].get<std::string>() << std::setw(20)
                  << (c["due"].get<std::string>() + (c.value("expired", false) ? " expired" : ""))
                  << c["lab"].get<std::string>() << "\n";
      }
    });
  });
}

}  // namespace metabench::cli
