// Durability report picture: files, content, the log cycle axis, and runs with little or missing data.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "analysis/report/durability_report.h"
#include "analysis/report/plot.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using analysis::DurabilityCycle;

namespace {

constexpr double kNaN = DurabilityCycle::kNone;

// A bistable-spring-like force-deflection loop: up to a peak, through zero, a valley, and back, scaled by
// `stiffness` (a fatigued spring is softer).
std::vector<analysis::CurvePoint> loop(double stiffness) {
  std::vector<analysis::CurvePoint> out;
  auto f = [&](double d) { return stiffness * d * (d - 2) * (d - 4); };
  for (int i = 0; i <= 100; ++i) out.push_back({0.05 * i, f(0.05 * i)});
  for (int i = 100; i >= 0; --i) out.push_back({0.05 * i, 0.8 * f(0.05 * i)});
  return out;
}

// A run stopped after cycle 12 345 (of 100 000), thinned log-spaced like the daemon's report data: the charge
// force falls with log(cycle) until it crosses the threshold; in the last cycles the spring no longer snaps
// back (no trigger force).
analysis::DurabilityReportData degradingRun() {
  analysis::DurabilityReportData r;
  r.run_id = 17;
  r.specimen = "S-0412";
  r.subtitle = "completed, 2024-05-02 18:04 to 2024-05-03 06:10";
  r.last_cycle = 12345;
  r.cycles_total = 100000;
  r.stop_reason = "force_drop";
  r.reference_charge_force_n = 2.4;
  r.stop_drop_pct = 20;
  r.stop_threshold_n = 2.4 * 0.8;
  std::int64_t last = -1;
  for (int i = 0; i <= 400; ++i) {
    const auto cycle = static_cast<std::int64_t>(std::floor(std::pow(12346.0, i / 400.0))) - 1;
    if (cycle <= last) continue;
    last = cycle;
    DurabilityCycle c;
    c.cycle = cycle;
    c.t_s = 3.5 * static_cast<double>(cycle);
    const double wear = 0.05 * std::log10(1.0 + static_cast<double>(cycle));
    c.charge_force_n = 2.4 * (1 - wear) - (cycle > 11000 ? 0.1 : 0);
    c.snapped = cycle < 12000;
    c.trigger_force_n = *c.snapped ? 0.9 * (1 - 1.5 * wear) : kNaN;
    c.energy_in_mj = 4.0 * (1 - wear);
    c.energy_out_mj = 3.1 * (1 - 2 * wear);
    c.hysteresis_mj = c.energy_in_mj - c.energy_out_mj;
    r.cycles.push_back(c);
  }
  r.raw = {{0, "first", loop(0.5)}, {6172, "middle", loop(0.45)}, {12345, "last", loop(0.39)}};
  return r;
}

std::size_t count(const std::string& s, const std::string& what) {
  std::size_t n = 0;
  for (auto p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

bool hasText(const std::string& svg, const std::string& text) {
  return svg.find(">" + text + "<") != std::string::npos;
}

// Every element opened is closed in order (the document is well formed as far as its tags go).
::testing::AssertionResult tagsBalanced(const std::string& svg) {
  static const std::regex tag(R"(<(/?)([A-Za-z][A-Za-z0-9]*)[^>]*?(/?)>)");
  std::vector<std::string> open;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), tag); it != std::sregex_iterator(); ++it) {
    const auto& m = *it;
    if (m[3].length() > 0) continue;  // <x ... />
    if (m[1].length() == 0) {
      open.push_back(m[2]);
    } else if (open.empty() || open.back() != m[2]) {
      return ::testing::AssertionFailure()
             << "</" << m[2] << "> closes " << (open.empty() ? "nothing" : open.back());
    } else {
      open.pop_back();
    }
  }
  if (!open.empty()) return ::testing::AssertionFailure() << "<" << open.back() << "> is never closed";
  return ::testing::AssertionSuccess();
}

// The texts centred on the baseline `y` (as the SVG writes it): the x tick labels of one panel.
std::set<std::string> labelsAt(const std::string& svg, const std::string& y) {
  const std::regex text("<text x=\"[0-9.]+\" y=\"" + y + "\"[^>]*text-anchor=\"middle\"[^>]*>([^<]*)</text>");
  std::set<std::string> out;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), text); it != std::sregex_iterator(); ++it)
    out.insert((*it)[1]);
  return out;
}

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class DurabilityReportFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = metabench::testing::TestDir(metabench::testing::testDirName("durability-report"));
  }
  // Writes `r` as PNG and SVG and checks both files: the PNG signature and its decoded size, a well-formed
  // SVG document. Returns the SVG text.
  std::string writeBoth(const analysis::DurabilityReportData& r) {
    const auto png = dir_ / "report.png", svg = dir_ / "report.SVG";
    analysis::writeDurabilityReport(r, png.string());
    analysis::writeDurabilityReport(r, svg.string());
    const std::string bytes = readFile(png);
    EXPECT_GT(bytes.size(), 8u);
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
    const cv::Mat img =
        cv::imdecode(std::vector<unsigned char>(bytes.begin(), bytes.end()), cv::IMREAD_COLOR);
    EXPECT_FALSE(img.empty());
    if (!img.empty()) {
      EXPECT_EQ(img.cols, 1650);  // 1100 × 1.5
      EXPECT_EQ(img.rows, 1770);  // 1180 × 1.5
    }
    const std::string text = readFile(svg);
    EXPECT_EQ(text.rfind("<?xml", 0), 0u);
    EXPECT_NE(text.find("</svg>"), std::string::npos);
    EXPECT_TRUE(tagsBalanced(text));
    return text;
  }
  metabench::testing::TestDir dir_;  // removed when the test passes
};

}  // namespace

TEST(DurabilityPlot, LogAxisFromOneEndsAtANiceValueAndLabelsDecades) {
  const auto a = analysis::plot::logAxisFromOne(12344, 100, 900);
  EXPECT_TRUE(a.log);
  EXPECT_DOUBLE_EQ(a.lo, 1);
  EXPECT_DOUBLE_EQ(a.hi, 20000);
  EXPECT_DOUBLE_EQ(a.map(1), 100);
  EXPECT_DOUBLE_EQ(a.map(20000), 900);
  EXPECT_NEAR(a.map(100) - a.map(10), a.map(1000) - a.map(100), 1e-9);  // equal spacing per decade
  EXPECT_TRUE(std::isnan(a.map(0)));
  std::vector<std::string> labels;
  for (const auto& t : analysis::plot::ticks(a))
    if (!t.label.empty()) labels.push_back(t.label);
  EXPECT_EQ(labels, (std::vector<std::string>{"1", "10", "100", "1k", "10k"}));
  // Short axes get 2 and 5 labelled too; a run of a few cycles still has an axis to 10.
  const auto shorter = analysis::plot::logAxisFromOne(3, 0, 1);
  EXPECT_DOUBLE_EQ(shorter.hi, 10);
  labels.clear();
  for (const auto& t : analysis::plot::ticks(shorter))
    if (!t.label.empty()) labels.push_back(t.label);
  EXPECT_EQ(labels, (std::vector<std::string>{"1", "2", "5", "10"}));
}

TEST(DurabilityPlot, NumberFormats) {
  EXPECT_EQ(analysis::plot::grouped(12345), "12 345");
  EXPECT_EQ(analysis::plot::grouped(100000), "100 000");
  EXPECT_EQ(analysis::plot::grouped(999), "999");
  EXPECT_EQ(analysis::plot::duration(45), "45 s");
  EXPECT_EQ(analysis::plot::duration(3725), "1 h 02 min");
  EXPECT_EQ(analysis::plot::duration(2 * 86400 + 4 * 3600 + 10), "2 d 04 h");
  EXPECT_EQ(analysis::plot::duration(kNaN), "-");
}

TEST(DurabilityReport, StopReasonTexts) {
  EXPECT_EQ(analysis::durabilityStopReasonText("break"), "the specimen broke");
  EXPECT_EQ(analysis::durabilityStopReasonText("force_drop"), "charge force fell below the stop threshold");
  EXPECT_EQ(analysis::durabilityStopReasonText("something_new"), "something_new");
  EXPECT_EQ(analysis::durabilityStopReasonText(""), "not stopped");
}

TEST_F(DurabilityReportFiles, DegradingRunHasPanelsLabelsAndTitle) {
  const std::string svg = writeBoth(degradingRun());
  // Title: run, specimen, cycles completed, the stop reason in words and as stored.
  EXPECT_TRUE(hasText(svg, "Durability   run 17   S-0412"));
  EXPECT_TRUE(hasText(svg, "12 345 of 100 000 cycles completed"));
  EXPECT_TRUE(hasText(svg, "stopped: charge force fell below the stop threshold (force_drop)"));
  // Axes with units; the cycle axis says how cycle 0 is drawn.
  EXPECT_EQ(count(svg, ">force [N]<"), 1u);
  EXPECT_EQ(count(svg, ">energy [mJ]<"), 1u);
  EXPECT_EQ(count(svg, ">cycle (log scale from 1; cycle 0, the characterisation cycle, left of the break)<"),
            2u);
  EXPECT_TRUE(hasText(svg, "deflection d [mm]"));
  EXPECT_TRUE(hasText(svg, "force F [N]  (push &gt; 0)"));
  // The tick labels under both cycle panels: cycle 0 in its slot, then the decades.
  const std::set<std::string> cycle_ticks{"0", "1", "10", "100", "1k", "10k"};
  EXPECT_EQ(labelsAt(svg, "414.00"), cycle_ticks);
  EXPECT_EQ(labelsAt(svg, "710.00"), cycle_ticks);
  // Stop threshold and reference, labelled with their values.
  EXPECT_TRUE(hasText(svg, "stop threshold"));
  EXPECT_TRUE(hasText(svg, "1.92 N (-20 %)"));
  EXPECT_TRUE(hasText(svg, "reference"));
  EXPECT_TRUE(hasText(svg, "2.40 N charge force"));
  // Legends: forces, the cycles that did not snap, energies, the raw cycles by number.
  for (const char* label : {"charge force (peak push)", "trigger force (pull valley)", "did not snap",
                            "energy in (push work)", "energy out (returned)", "hysteresis (lost)",
                            "cycle 0 (first)", "cycle 6 172 (middle)", "cycle 12 345 (last)"}) {
    EXPECT_TRUE(hasText(svg, label)) << label;
  }
  EXPECT_NE(svg.find(" (thinned, log-spaced). Energies in mJ = N mm.<"), std::string::npos);
  // Key figures: the last charge force against the reference.
  EXPECT_TRUE(hasText(svg, "last vs reference"));
  const auto r = degradingRun();
  const double change = 100 * (r.cycles.back().charge_force_n - 2.4) / 2.4;
  char expected[32];
  std::snprintf(expected, sizeof expected, "%+.1f %%", change);
  EXPECT_TRUE(hasText(svg, expected)) << expected;
  // The threshold is the one dashed data line (the other dashes are the two axis breaks).
  auto no_threshold = r;
  no_threshold.stop_threshold_n = kNaN;
  const std::string without = analysis::durabilityReportSvg(no_threshold);
  EXPECT_EQ(count(svg, "stroke-dasharray") - count(without, "stroke-dasharray"), 1u);
  EXPECT_EQ(count(svg, ">stop threshold<") - count(without, ">stop threshold<"), 1u);  // its margin label
}

TEST_F(DurabilityReportFiles, PngShowsTheChargeForceAndTheThreshold) {
  const auto png = analysis::durabilityReportPng(degradingRun(), 1.0);
  const cv::Mat img = cv::imdecode(png, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  // Pixels of the charge-force blue inside the force panel, and of the threshold red.
  auto pixels = [&](int r, int g, int b, cv::Rect area) {
    int n = 0;
    for (int y = area.y; y < area.y + area.height; ++y) {
      for (int x = area.x; x < area.x + area.width; ++x) {
        const auto& p = img.at<cv::Vec3b>(y, x);
        if (std::abs(p[2] - r) < 20 && std::abs(p[1] - g) < 20 && std::abs(p[0] - b) < 20) ++n;
      }
    }
    return n;
  };
  const cv::Rect force_panel(90, 124, 840, 270);
  EXPECT_GT(pixels(13, 71, 161, force_panel), 500);
  EXPECT_GT(pixels(198, 40, 40, force_panel), 200);
}

TEST_F(DurabilityReportFiles, NoRawCyclesNoCycles) {
  analysis::DurabilityReportData r;
  r.run_id = 3;
  r.cycles_total = 1000;
  const std::string svg = writeBoth(r);
  EXPECT_TRUE(hasText(svg, "0 of 1 000 cycles completed"));
  EXPECT_TRUE(hasText(svg, "not stopped"));
  EXPECT_EQ(count(svg, ">no completed cycles<"), 2u);
  EXPECT_TRUE(hasText(svg, "no raw samples kept"));
  EXPECT_TRUE(hasText(svg, "none kept"));
  EXPECT_FALSE(hasText(svg, "charge force (peak push)"));
}

TEST_F(DurabilityReportFiles, OneCycleIsADotAtCycleZero) {
  analysis::DurabilityReportData r;
  r.run_id = 4;
  r.last_cycle = 0;
  r.cycles_total = 0;  // not known
  r.stop_reason = "break";
  DurabilityCycle c;
  c.cycle = 0;
  c.charge_force_n = 2.1;
  c.energy_in_mj = 3;
  r.cycles = {c};
  r.raw = {{0, "first", loop(0.5)}};
  const std::string svg = writeBoth(r);
  EXPECT_TRUE(hasText(svg, "0 cycles completed"));  // cycle 0 characterises: no test cycle yet
  EXPECT_TRUE(hasText(svg, "stopped: the specimen broke (break)"));
  // The single value of each series is a dot in the colour of its series.
  EXPECT_EQ(count(svg, "<circle"), 2u);
  EXPECT_NE(svg.find("fill=\"#0d47a1\""), std::string::npos);
  EXPECT_TRUE(hasText(svg, "cycle 0 (first)"));
  EXPECT_TRUE(hasText(svg, "charge force (peak push)"));
  EXPECT_EQ(svg.find("thinned"), std::string::npos);
  EXPECT_FALSE(hasText(svg, "trigger force (pull valley)"));  // never measured
}

TEST_F(DurabilityReportFiles, MissingValuesBreakTheLines) {
  auto r = degradingRun();
  auto whole = analysis::durabilityReportSvg(r);
  // A gap of missing charge forces in the middle: the charge line is drawn in two pieces.
  for (std::size_t i = r.cycles.size() / 3; i < r.cycles.size() / 2; ++i) r.cycles[i].charge_force_n = kNaN;
  const std::string svg = writeBoth(r);
  const std::string charge_line = "stroke=\"#0d47a1\" stroke-width=\"1.80\"";
  EXPECT_EQ(count(whole, charge_line), 1u);
  EXPECT_EQ(count(svg, charge_line), 2u);
  // Nothing but missing values: the series is left out of the legend.
  for (auto& c : r.cycles) c.trigger_force_n = kNaN;
  EXPECT_FALSE(hasText(analysis::durabilityReportSvg(r), "trigger force (pull valley)"));
}

TEST_F(DurabilityReportFiles, ResumesAreMarkedOnBothCyclePanels) {
  auto r = degradingRun();
  const std::string resume_line = "stroke=\"#6a1b9a\" stroke-width=\"1.20\"";
  const std::string plain = analysis::durabilityReportSvg(r);
  EXPECT_EQ(count(plain, resume_line), 0u);
  EXPECT_FALSE(hasText(plain, "resumed"));
  // Cycles 10 and 11 are both listed; around 4 000 the rows are thinned, so the resume is only known to
  // within the gap before the first row after it.
  ASSERT_TRUE(std::any_of(r.cycles.begin(), r.cycles.end(), [](auto& c) { return c.cycle == 11; }));
  auto after = std::find_if(r.cycles.begin(), r.cycles.end(), [](auto& c) { return c.cycle >= 4000; });
  ASSERT_NE(after, r.cycles.end());
  ASSERT_GT(after->cycle - std::prev(after)->cycle, 1);
  r.resumed_at = {11};
  const std::string svg = writeBoth(r);
  EXPECT_EQ(count(svg, resume_line), 2u);  // force and energy panels
  EXPECT_EQ(count(svg, ">resumed<"), 2u);  // the label in the force panel and the key figure
  EXPECT_TRUE(hasText(svg, "at cycle 11"));
  r.resumed_at = {11, after->cycle, 9000, 10000};
  EXPECT_TRUE(hasText(analysis::durabilityReportSvg(r),
                      "at cycles 11, ~" + analysis::plot::grouped(after->cycle) + ", ~9 000 and 1 more"));
}

TEST_F(DurabilityReportFiles, OtherExtensionsAreRefused) {
  EXPECT_THROW(analysis::writeDurabilityReport(degradingRun(), (dir_ / "report.pdf").string()),
               std::invalid_argument);
  EXPECT_THROW(analysis::writeDurabilityReport(degradingRun(), (dir_ / "missing" / "report.svg").string()),
               std::runtime_error);
}

// A mechanism's run: 40 cycles, every other one tracked, the path error growing as the hinges wear, the
// peak handle force falling; cycle 30 was tracked and saw no marker.
analysis::DurabilityReportData mechanismRun() {
  analysis::DurabilityReportData r;
  r.run_id = 21;
  r.specimen = "FOUR-BAR";
  r.mechanism = true;
  r.last_cycle = 40;
  r.cycles_total = 5000;
  r.stop_reason = "path_error";
  r.reference_charge_force_n = 1.16;
  r.stop_drop_pct = 30;
  r.stop_threshold_n = 1.16 * 0.7;
  r.stop_path_rms_mm = 0.1;
  for (int cycle = 0; cycle <= 40; ++cycle) {
    DurabilityCycle c;
    c.cycle = cycle;
    c.t_s = 3.9 * (cycle + 1);
    c.handle_force_max_n = 1.16 * (1 - 0.005 * cycle);
    c.energy_in_mj = 5.3;
    c.energy_out_mj = 4.9;
    c.hysteresis_mj = 0.4;
    if (cycle % 2 == 0) {
      c.markers_tracked = cycle == 30 ? 0 : 4;
      if (cycle != 30) {
        c.path_rms_mm = 0.044 + 0.0016 * cycle;
        c.path_max_mm = 2.6 * c.path_rms_mm;
      }
    }
    r.cycles.push_back(c);
  }
  analysis::DurabilityRawCycle raw;
  raw.cycle = 0;
  raw.label = "first";
  for (int i = 0; i <= 50; ++i) raw.points.push_back({0.2 * i, 0.1 * 0.2 * i});
  r.raw.push_back(raw);
  return r;
}

TEST_F(DurabilityReportFiles, MechanismRunShowsPeakForceAndPathError) {
  const auto r = mechanismRun();
  const std::string svg = writeBoth(r);
  EXPECT_TRUE(hasText(svg, "Durability (mechanism)   run 21   FOUR-BAR"));
  EXPECT_TRUE(hasText(svg, "stopped: the path error stayed above the stop threshold (path_error)"));
  EXPECT_TRUE(hasText(svg, "Peak handle force per cycle"));
  EXPECT_TRUE(hasText(svg, "Path error per tracked cycle"));
  EXPECT_EQ(count(svg, ">path error [mm]<"), 1u);
  EXPECT_EQ(count(svg, ">energy [mJ]<"), 0u);  // the path panel takes the energy panel's place
  EXPECT_TRUE(hasText(svg, "handle travel s [mm]"));
  for (const char* label : {"peak handle force", "path error (RMS)", "largest", "no marker seen",
                            "0.100 mm RMS", "1.16 N peak force", "0.812 N (-30 %)"}) {
    EXPECT_TRUE(hasText(svg, label)) << label;
  }
  // Key figures: first and last path error of the tracked cycles, the tracked cycles drawn.
  EXPECT_TRUE(hasText(svg, "path error, first"));
  EXPECT_TRUE(hasText(svg, "0.0440 mm  (cycle 0)"));
  EXPECT_TRUE(hasText(svg, "0.108 mm  (cycle 40)"));
  EXPECT_TRUE(hasText(svg, "tracked cycles drawn"));
  EXPECT_TRUE(hasText(svg, "21"));
  // The two thresholds are the dashed data lines (the other dashes are the axis breaks).
  auto off = r;
  off.stop_path_rms_mm = 0;
  off.stop_threshold_n = kNaN;
  EXPECT_EQ(count(svg, "stroke-dasharray") - count(analysis::durabilityReportSvg(off), "stroke-dasharray"),
            2u);
  // The tracked cycles' path error is one joined line over the cycles between (untracked: no value).
  EXPECT_GT(count(svg, "<circle"), 15u);
  EXPECT_EQ(analysis::durabilityStopReasonText("force_drop", true),
            "peak handle force fell below the stop threshold");
  EXPECT_EQ(analysis::durabilityStopReasonText("no_markers"), "a tracked cycle saw none of the markers");
}
