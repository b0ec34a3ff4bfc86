// libFuzzer target: the specimen CSV reader of `metabench specimen import` (daemon/cli/output.h). The reader
// takes a path, so each input is written to a scratch file first.
// Invariants: only CliError (exit code 2, message naming the file) escapes; every row is an object whose
// "params" are finite numbers.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "daemon/cli/client.h"
#include "daemon/cli/output.h"

namespace {

// In memory where possible (/dev/shm): on a busy disk the file write dominates the run time.
const std::string& scratchPath() {
  static const std::string path = [] {
    const char* env = std::getenv("TMPDIR");
    std::string dir = env && *env ? env : access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    return dir + "/fuzz_specimen_csv." + std::to_string(getpid()) + ".csv";
  }();
  return path;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = scratchPath();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  try {
    for (const auto& row : metabench::cli::readSpecimenCsv(path)) {
      if (!row.is_object() || !row.contains("params") || !row["params"].is_object()) std::abort();
      for (const auto& [key, value] : row["params"].items())
        if (!value.is_number() || !std::isfinite(value.get<double>())) std::abort();
    }
  } catch (const metabench::cli::CliError& e) {
    if (e.exitCode() != 2 || std::string(e.what()).find(path) == std::string::npos) std::abort();
  }
  return 0;
}
