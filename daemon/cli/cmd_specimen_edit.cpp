// `metabench specimen edit ID` and `metabench specimen relabel ID LABEL`, through the daemon (README "Command
// line", "Many benches").
#include <iostream>
#include <map>
#include <memory>

#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"

namespace metabench::cli {

void registerSpecimenEditCommands(CLI::App& specimen, Context& ctx) {
  {
    auto* edit = specimen.add_subcommand(
        "edit", "change a specimen's notes, batch, material or printer (on the bench that registered it)");
    auto id = std::make_shared<std::int64_t>(0);
    auto values = std::make_shared<std::map<std::string, std::string>>();
    edit->add_option("ID", *id, "specimen id")->required()->check(CLI::PositiveNumber);
    std::map<std::string, CLI::Option*> options;
    for (const char* field : {"notes", "batch", "material", "printer"})
      options[field] = edit->add_option(std::string("--") + field, (*values)[field],
                                        std::string("the new ") + field + " (\"\" to clear)");
    edit->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    edit->callback([&ctx, id, values, options] {
      guarded(ctx, [&] {
        nlohmann::json body = nlohmann::json::object();
        for (const auto& [field, option] : options)
          if (option->count() > 0) body[field] = values->at(field);
        if (body.empty())
          throw CliError("nothing to change: give --notes, --batch, --material or --printer", 2);
        Client client(ctx);
        auto s = client.post("/specimens/" + std::to_string(*id) + "/edit", body);
        if (ctx.json) {
          std::cout << s.dump(2) << std::endl;
          return;
        }
        std::cout << "specimen " << s["id"] << " " << s["label"].get<std::string>() << ": batch '"
                  << s["batch"].get<std::string>() << "', material '" << s["material"].get<std::string>()
                  << "', printer '" << s["printer"].get<std::string>() << "', notes '"
                  << s["notes"].get<std::string>() << "'\n";
      });
    });
  }
  {
    auto* relabel = specimen.add_subcommand(
        "relabel",
        "give a specimen of this bench a new label (resolves a label conflict with another bench)");
    auto id = std::make_shared<std::int64_t>(0);
    auto label = std::make_shared<std::string>();
    relabel->add_option("ID", *id, "specimen id")->required()->check(CLI::PositiveNumber);
    relabel->add_option("LABEL", *label, "the new label, in use on no bench")->required();
    relabel->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    relabel->callback([&ctx, id, label] {
      guarded(ctx, [&] {
        Client client(ctx);
        auto s = client.post("/specimens/" + std::to_string(*id) + "/relabel", {{"label", *label}}, 60);
        if (ctx.json) {
          std::cout << s.dump(2) << std::endl;
          return;
        }
        std::cout << "specimen " << s["id"] << " relabelled '" << s["previous_label"].get<std::string>()
                  << "' -> '" << s["label"].get<std::string>() << "'";
        if (s.value("pushed", false)) std::cout << "; the lab database has it";
        std::cout << "\n";
      });
    });
  }
}

}  // namespace metabench::cli
