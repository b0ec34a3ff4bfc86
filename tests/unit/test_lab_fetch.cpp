// Which lab runs a bench may fetch (daemon/lab/lab_fetch.h): each refusal names the run and says why.
#include <gtest/gtest.h>

#include <string>

#include "daemon/lab/lab_fetch.h"

using metabench::daemon::lab::LabRunRef;
using metabench::daemon::lab::whyNotFetchable;

namespace {

// A completed spring run of bench-a, every sample of it in the lab database.
LabRunRef fetchable() {
  LabRunRef r;
  r.global_id = 17;
  r.bench = "bench-a";
  r.local_id = 4;
  r.method = "spring";
  r.state = "completed";
  r.source = "bench";
  r.sample_count = 9000;
  r.samples_in_lab = 9000;
  r.specimen_global_id = 3;
  r.specimen_bench = "bench-a";
  r.specimen_local_id = 2;
  r.label = "S1";
  r.cell_type = "bistable_spring";
  return r;
}

struct Case {
  const char* what;
  void (*change)(LabRunRef&);
  const char* says;  // empty: fetchable
};

const Case kCases[] = {
    {"a completed spring run", [](LabRunRef&) {}, ""},
    {"a run of a specimen registered here", [](LabRunRef& r) { r.specimen_bench = "bench-b"; }, ""},
    {"this bench's own", [](LabRunRef& r) { r.bench = "bench-b"; }, "is this bench's own run 4"},
    {"still running", [](LabRunRef& r) { r.state = "running"; }, "is running; only completed runs"},
    {"aborted", [](LabRunRef& r) { r.state = "aborted"; }, "is aborted"},
    {"an imported recording", [](LabRunRef& r) { r.source = "imported"; },
     "an imported recording or dataset"},
    {"no specimen", [](LabRunRef& r) { r.specimen_global_id.reset(); }, "names no specimen"},
    {"the load frame", [](LabRunRef& r) { r.cell_type = "rigid_stop"; }, "load frame, which belongs to"},
    {"a motion run", [](LabRunRef& r) { r.method = "motion"; }, "tracked marker paths are not in the lab"},
    {"summary only", [](LabRunRef& r) { r.samples_in_lab = 0; }, "holds 0 of them"},
    {"samples not all pushed", [](LabRunRef& r) { r.samples_in_lab = 8999; }, "holds 8999 of them"},
    {"no samples at all", [](LabRunRef& r) { r.sample_count = r.samples_in_lab = 0; }, "has 0 samples"},
};

}  // namespace

TEST(LabFetch, EachRefusalNamesTheRunAndSaysWhy) {
  for (const auto& c : kCases) {
    LabRunRef r = fetchable();
    c.change(r);
    const std::string why = whyNotFetchable(r, "bench-b");
    if (std::string(c.says).empty()) {
      EXPECT_EQ(why, "") << c.what;
      continue;
    }
    EXPECT_NE(why.find("run 17 (bench '" + r.bench + "' run 4)"), std::string::npos) << c.what << ": " << why;
    EXPECT_NE(why.find(c.says), std::string::npos) << c.what << ": " << why;
  }
}
