// `metabench dashboard`: a one-time login link to the daemon's web dashboard (README "Dashboard"), opened in
// the browser when there is a display.
#include <fcntl.h>
#include <spawn.h>

#include <cstdlib>
#include <iostream>

#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"

extern char** environ;

namespace metabench::cli {

namespace {

// Starts `xdg-open url` without waiting for the browser; false when it cannot be started.
bool openInBrowser(const std::string& url) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  std::string program = "xdg-open";
  std::string arg = url;
  char* argv[] = {program.data(), arg.data(), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, "xdg-open", &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  return rc == 0;
}

}  // namespace

void registerDashboardCommands(CLI::App& app, Context& ctx) {
  static bool no_open = false;
  auto* cmd = app.add_subcommand(
      "dashboard",
      "print a one-time login link to the daemon's web dashboard (and open it when there is a display)");
  cmd->add_flag("--no-open", no_open, "only print the link, even when $DISPLAY is set");
  cmd->callback([&ctx] {
    guarded(ctx, [&] {
      auto out = Client(ctx).post("/dashboard/login-code", nlohmann::json::object(), 10);
      const std::string url = out.at("url").get<std::string>();
      const char* display = std::getenv("DISPLAY");
      const bool open = !no_open && display && *display;
      if (ctx.json) {
        std::cout << out.dump(2) << std::endl;
      } else {
        std::cout << url << "\n";
        std::cerr << "metabench: the login code works once, within " << out.value("expires_s", 0.0)
                  << " s; the browser then keeps a session\n";
      }
      if (open && !openInBrowser(url))
        std::cerr << "metabench: cannot start xdg-open; open the link by hand\n";
    });
  });
}

}  // namespace metabench::cli
