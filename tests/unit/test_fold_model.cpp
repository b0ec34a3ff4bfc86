// The fold-row model: the thesis's row of four cells, the fitted fold-force law, the thesis's geometry
// formulas, the force–compression curve with its drops, and refused input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "sim/fold/fold_model.h"

using namespace metabench;

namespace {

std::vector<double> thesisHinges() {
  std::vector<double> out;
  for (const auto& p : sim::thesisFoldRow()) out.push_back(p.hinge_thickness_mm);
  return out;
}

sim::FoldRowModel row(const std::vector<double>& hinges, const sim::ParamValues& params = {},
                      const std::string& material = sim::kDefaultFoldMaterial) {
  return sim::FoldRowModel(material, params, {{sim::kHingeThicknessKey, hinges}});
}

// The message of the ParamError that `make` throws ("" when it throws none).
template <typename F>
std::string paramError(F make) {
  try {
    make();
  } catch (const sim::ParamError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(FoldModel, ThesisDataAreTheRowOfFigure611) {
  const auto& d = sim::thesisFoldRow();
  ASSERT_EQ(d.size(), 4u);
  EXPECT_EQ(thesisHinges(), (std::vector<double>{0.6, 0.8, 0.4, 1.0}));
  EXPECT_DOUBLE_EQ(d[0].fold_force_n, 3.65);
  EXPECT_DOUBLE_EQ(d[1].fold_force_n, 6.4);
  EXPECT_DOUBLE_EQ(d[2].fold_force_n, 3.0);
  EXPECT_DOUBLE_EQ(d[3].fold_force_n, 8.15);
}

// The fitted constants are the least-squares line of F over t³ through the thesis's four points, and that
// line fits them far better than a pure cubic through the origin.
TEST(FoldModel, FittedConstantsAreTheLeastSquaresFitOfTheThesisRow) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  const auto& d = sim::thesisFoldRow();
  for (const auto& p : d) {
    const double x = std::pow(p.hinge_thickness_mm, 3);
    sx += x;
    sy += p.fold_force_n;
    sxx += x * x;
    sxy += x * p.fold_force_n;
  }
  const double n = static_cast<double>(d.size());
  const double beta = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  const double f0 = (sy - beta * sx) / n;
  EXPECT_NEAR(sim::kFoldFitOffsetN, f0, 5e-5);
  EXPECT_NEAR(sim::kFoldFitCubicNPerMm3, beta, 5e-5);
  const double pure = sxy / sxx;
  double rms_fit = 0, rms_pure = 0;
  for (const auto& p : d) {
    const double x = std::pow(p.hinge_thickness_mm, 3);
    rms_fit += std::pow(f0 + beta * x - p.fold_force_n, 2) / n;
    rms_pure += std::pow(pure * x - p.fold_force_n, 2) / n;
  }
  EXPECT_LT(std::sqrt(rms_fit), 0.5);
  EXPECT_GT(std::sqrt(rms_pure), 3 * std::sqrt(rms_fit));
}

TEST(FoldModel, ThesisRowFoldsInThicknessOrderWithinFifteenPercent) {
  const auto model = row(thesisHinges());
  const auto p = model.predict();
  ASSERT_EQ(p.events.size(), 4u);
  const std::vector<std::size_t> order = {2, 0, 1, 3};  // 0.4, 0.6, 0.8, 1.0 mm
  for (std::size_t k = 0; k < order.size(); ++k) {
    const auto& e = p.events[k];
    EXPECT_EQ(e.cell, order[k]) << "fold " << k;
    const double measured = sim::thesisFoldRow()[e.cell].fold_force_n;
    EXPECT_NEAR(e.force_n, measured, 0.15 * measured) << "cell " << e.cell;
    EXPECT_LT(e.force_after_n, e.force_n);
    if (k > 0) {
      EXPECT_GT(e.position_mm, p.events[k - 1].position_mm);
    }
  }
  EXPECT_GT(p.events[0].position_mm, 0);
}

TEST(FoldModel, FoldForceGrowsWithHingeThicknessModulusAndDepth) {
  const std::vector<double> hinges = {0.2, 0.3, 0.45, 0.6, 0.9, 1.2, 1.4};
  const auto model = row(hinges);
  for (std::size_t i = 1; i < hinges.size(); ++i) EXPECT_GT(model.foldForceN(i), model.foldForceN(i - 1));
  const auto pla = row(hinges, {}, "pla");
  const auto deep = row(hinges, {{"cell_depth_mm", 15}});
  for (std::size_t i = 0; i < hinges.size(); ++i) {
    EXPECT_NEAR(pla.foldForceN(i) / model.foldForceN(i), 2400.0 / 12, 1e-9);
    EXPECT_NEAR(deep.foldForceN(i) / model.foldForceN(i), 2, 1e-12);
  }
  // The modulus is a parameter: its default comes from the material, --set overrides it.
  EXPECT_DOUBLE_EQ(pla.params().at("youngs_modulus_mpa"), 2400);
  EXPECT_NEAR(row(hinges, {{"youngs_modulus_mpa", 24}}).foldForceN(0), 2 * model.foldForceN(0), 1e-12);
}

// One drop per fold, at the fold's position; the force rises everywhere else; the curve ends at the row's
// maximum compression.
TEST(FoldModel, CurveHasOneDropPerFold) {
  for (const auto& hinges : {thesisHinges(), std::vector<double>{0.5}, std::vector<double>{0.7, 0.3, 0.5},
                             std::vector<double>{0.5, 0.5}}) {
    const auto p = row(hinges).predict(0.1);
    ASSERT_EQ(p.events.size(), hinges.size());
    std::vector<double> drops;
    for (std::size_t i = 1; i < p.curve.size(); ++i) {
      const auto &a = p.curve[i - 1], &b = p.curve[i];
      EXPECT_GE(b.position_mm, a.position_mm);
      if (b.force_n < a.force_n) {
        EXPECT_EQ(b.position_mm, a.position_mm) << "the force falls only in a snap";
        drops.push_back(b.position_mm);
      }
    }
    ASSERT_EQ(drops.size(), p.events.size());
    for (std::size_t k = 0; k < drops.size(); ++k) EXPECT_DOUBLE_EQ(drops[k], p.events[k].position_mm);
    EXPECT_DOUBLE_EQ(p.curve.front().position_mm, 0);
    EXPECT_DOUBLE_EQ(p.curve.back().position_mm, p.max_compression_mm);
    EXPECT_GE(p.max_compression_mm, row(hinges).rowMaxCompressionMm());
  }
}

// Equal hinges fold one after the other at the same force, the leftmost first.
TEST(FoldModel, EqualHingesFoldLeftToRightAtEqualForce) {
  const auto p = row({0.5, 0.5, 0.5}).predict();
  ASSERT_EQ(p.events.size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(p.events[k].cell, k);
    EXPECT_NEAR(p.events[k].force_n, p.events[0].force_n, 1e-12);
  }
}

// Before the first fold the cells act as springs in series: F = x / Σ 1/k_i.
TEST(FoldModel, PrefoldCurveIsTheSeriesStiffness) {
  const auto model = row(thesisHinges());
  double compliance = 0;
  for (std::size_t i = 0; i < 4; ++i) compliance += 1 / model.prefoldStiffnessNPerMm(i);
  const auto p = model.predict();
  EXPECT_NEAR(p.events[0].position_mm, model.foldForceN(2) * compliance, 1e-9);
  for (const auto& pt : p.curve) {
    if (pt.position_mm >= p.events[0].position_mm) break;
    EXPECT_NEAR(pt.force_n, pt.position_mm / compliance, 1e-9);
  }
}

// Hand-computed: c = 20, w = 1.5, m = 2, t = 1.2 mm: a = 10 − 1.5 − 2 = 6.5 mm,
// amplitude = √(6.5² − 1.2²) = √40.81 = 6.3883 mm, compression ratio = (3 + 2.4 + 2) / 20 = 0.37.
TEST(FoldModel, AmplitudeAndCompressionRatioFollowTheThesisFormulas) {
  const auto model = row({0.5, 0.6}, {{"cell_width_mm", 20},
                                      {"wall_thickness_mm", 1.5},
                                      {"middle_connector_thickness_mm", 2},
                                      {"member_thickness_mm", 1.2}});
  EXPECT_DOUBLE_EQ(model.plateHalfLengthMm(), 6.5);
  EXPECT_NEAR(model.amplitudeMaxMm(), 6.38827, 1e-5);
  EXPECT_NEAR(model.compressionRatio(), 0.37, 1e-12);
  // Bump height h = √(a² − l²), l = a − s/2: flat at s = 0, s = 3 mm gives l = 5 and h = √(42.25 − 25).
  EXPECT_DOUBLE_EQ(model.bumpHeightMm(0), 0);
  EXPECT_NEAR(model.bumpHeightMm(3), std::sqrt(17.25), 1e-12);
  EXPECT_NEAR(model.foldStrokeMm(), 2 * (6.5 - 1.2), 1e-12);
  EXPECT_NEAR(model.bumpHeightMm(model.foldStrokeMm()), model.amplitudeMaxMm(), 1e-9);
  EXPECT_NEAR(model.bumpHeightMm(50), model.amplitudeMaxMm(), 1e-12);
  double previous = 0;
  for (double s = 0.5; s < model.foldStrokeMm(); s += 0.5) {
    EXPECT_GT(model.bumpHeightMm(s), previous);
    previous = model.bumpHeightMm(s);
  }
}

TEST(FoldModel, BadInputIsRefusedNamingTheKey) {
  const auto has = [](const std::string& message, const std::string& part) {
    return message.find(part) != std::string::npos;
  };
  EXPECT_TRUE(has(paramError([] { row({}); }), "hinge_thickness_mm"));
  EXPECT_TRUE(has(paramError([] { sim::FoldRowModel("ninjaflex", {}, {}); }), "hinge_thickness_mm"));
  EXPECT_TRUE(has(paramError([] { row({0.6, -0.4}); }), "hinge_thickness_mm' cell 1"));
  EXPECT_TRUE(has(paramError([] { row({0.6, 0}); }), "not positive"));
  EXPECT_TRUE(has(paramError([] { row({0.6, NAN}); }), "hinge_thickness_mm"));
  EXPECT_TRUE(has(paramError([] { row({1.6}); }), "member_thickness_mm"));
  EXPECT_TRUE(has(paramError([] { row({0.5}, {}, "rubber"); }), "rubber"));
  EXPECT_TRUE(has(paramError([] { row({0.5}, {{"cell_width_mm", -15}}); }), "cell_width_mm"));
  EXPECT_TRUE(has(paramError([] { row({0.5}, {{"hinge_mm", 1}}); }), "hinge_mm"));
  EXPECT_TRUE(has(paramError([] { row({0.5}, {{"cell_width_mm", 6}}); }), "cell_width_mm/2"));
  EXPECT_TRUE(has(paramError([] {
                    sim::FoldRowModel("ninjaflex", {}, {{"hinge_thickness_mm", {0.5}}, {"width_mm", {1}}});
                  }),
                  "width_mm"));
  EXPECT_TRUE(has(paramError([] { row({0.5}).predict(0); }), "step"));
  EXPECT_EQ(paramError([] { row({0.5}); }), "");
}

TEST(FoldModel, ListAssignmentsParse) {
  const auto [key, values] = sim::parseListAssignment("hinge_thickness_mm=0.6,0.8,0.4,1.0");
  EXPECT_EQ(key, "hinge_thickness_mm");
  EXPECT_EQ(values, (std::vector<double>{0.6, 0.8, 0.4, 1.0}));
  EXPECT_EQ(sim::parseListAssignment("h=2").second, std::vector<double>{2});
  EXPECT_TRUE(paramError([] { sim::parseListAssignment("h=0.6,,0.4"); }).find("'h'") != std::string::npos);
  EXPECT_TRUE(paramError([] { sim::parseListAssignment("h=0.6,thin"); }).find("thin") != std::string::npos);
  EXPECT_NE(paramError([] { sim::parseListAssignment("h="); }), "");
  EXPECT_NE(paramError([] { sim::parseListAssignment("=1,2"); }), "");
  // The scalar parser is unchanged: a list is not a number.
  EXPECT_NE(paramError([] { sim::parseAssignment("h=1,2"); }), "");
  EXPECT_EQ(sim::parseAssignment("twin=true").second, 1.0);
}
