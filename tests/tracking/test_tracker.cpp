// The frame-to-frame tracker on synthetic sequences: detection, accuracy, occlusion, loss and re-acquisition,
// duplicate ids, id filtering and bad input.
#include <gtest/gtest.h>

#include <map>

#include "analysis/tracking/tracker.h"
#include "sim/camera/marker_sequence.h"
#include "tests/tracking/marker_fixtures.h"

using namespace metabench;
namespace at = analysis::tracking;

namespace {

std::map<int, at::MarkerObservation> byId(const at::FrameObservations& f) {
  std::map<int, at::MarkerObservation> m;
  for (const auto& o : f.markers) m[o.id] = o;
  return m;
}

}  // namespace

// A short sequence with motion, perspective, blur, noise, drift and one marker sliding over another.
TEST(MarkerTracker, FollowsMovingMarkersAndNeverReportsAnOccludedOneAtAWrongPlace) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  sim::MarkerSequenceSpec spec;
  spec.size = {960, 540};
  spec.ids = {0, 1, 2, 3, 4};
  spec.sides_px = {48};
  spec.frames = 60;
  spec.motion_px = 30;
  at::MarkerTracker tracker({});
  long expected = 0, found = 0, occluded_frames = 0;
  double worst = 0, worst_occluded = 0;
  int full_searches = 0;
  for (int i = 0; i < spec.frames; ++i) {
    auto frame = sim::renderSequenceFrame(
        spec, [&](int id) { return dict.pattern(id); }, i);
    auto obs = tracker.process(frame.image, i, i / 30.0);
    full_searches += obs.full_search;
    EXPECT_TRUE(obs.warnings.empty());
    auto got = byId(obs);
    for (const auto& t : frame.truth) {
      auto it = got.find(t.id);
      if (t.visible_fraction >= 0.999 && t.inside_image) {
        ++expected;
        if (it == got.end()) continue;
        ++found;
        worst = std::max(worst, cv::norm(it->second.centre_px - t.centre_px));
      } else {
        ++occluded_frames;
        if (it != got.end())
          worst_occluded = std::max(worst_occluded, cv::norm(it->second.centre_px - t.centre_px));
      }
    }
    EXPECT_LE(got.size(), frame.truth.size());
  }
  EXPECT_GT(occluded_frames, 10);  // the sequence really has an occlusion
  EXPECT_GE(found, expected * 995 / 1000);
  EXPECT_LT(worst, 0.15);
  EXPECT_LT(worst_occluded, 0.5);
  EXPECT_LE(full_searches, spec.frames / 15 + 1);  // tracking, not detection, does the work
}

TEST(MarkerTracker, ReacquiresAMarkerThatLeftAndCameBackElsewhere) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  at::TrackerSettings s;
  s.full_search_interval = 5;
  at::MarkerTracker tracker(s);
  sim::RenderOptions o;
  int first_back = -1;
  for (int i = 0; i < 30; ++i) {
    std::vector<sim::PlanarPattern> scene = {trackingtest::arucoAt(dict, 1, {100, 100}, 48, 0.1)};
    bool present = i < 10 || i >= 15;
    if (present)
      scene.push_back(
          trackingtest::arucoAt(dict, 2, i < 10 ? cv::Point2d(300, 150) : cv::Point2d(500, 300), 48, -0.2));
    auto f = sim::renderPatterns({640, 400}, scene, o);
    auto got = byId(tracker.process(f.image, i, 0));
    EXPECT_EQ(got.count(1), 1u) << "frame " << i;
    if (!present) {
      EXPECT_EQ(got.count(2), 0u) << "frame " << i;
    }
    if (present && i >= 15 && got.count(2) && first_back < 0) {
      first_back = i;
      EXPECT_LT(cv::norm(got[2].centre_px - f.truth[1].centre_px), 0.1);
      EXPECT_EQ(got[2].source, at::ObservationSource::kAcquired);
    }
  }
  EXPECT_GE(first_back, 15);
  EXPECT_LE(first_back, 20);  // within one full-search interval
}

TEST(MarkerTracker, DuplicateIdsAreWarnedAboutAndNotReported) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  at::MarkerTracker tracker({});
  auto f = sim::renderPatterns(
      {640, 400},
      {trackingtest::arucoAt(dict, 4, {150, 150}, 48, 0), trackingtest::arucoAt(dict, 4, {450, 200}, 48, 0.3),
       trackingtest::arucoAt(dict, 6, {300, 300}, 48, 0)},
      {});
  auto obs = tracker.process(f.image, 0, 0);
  auto got = byId(obs);
  EXPECT_EQ(got.count(4), 0u);
  EXPECT_EQ(got.count(6), 1u);
  ASSERT_EQ(obs.warnings.size(), 1u);
  EXPECT_NE(obs.warnings[0].find("duplicate marker id 4"), std::string::npos) << obs.warnings[0];
}

TEST(MarkerTracker, AcceptsOnlyExpectedIds) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  at::TrackerSettings s;
  s.expected_ids = {6};
  at::MarkerTracker tracker(s);
  auto f = sim::renderPatterns(
      {640, 400},
      {trackingtest::arucoAt(dict, 4, {150, 150}, 48, 0), trackingtest::arucoAt(dict, 6, {400, 200}, 48, 0)},
      {});
  auto got = byId(tracker.process(f.image, 0, 0));
  EXPECT_EQ(got.size(), 1u);
  EXPECT_EQ(got.count(6), 1u);
}

TEST(MarkerTracker, BadSettingsAndFramesAreRefused) {
  at::TrackerSettings s;
  s.dictionary = "9x9_7";
  EXPECT_THROW(at::MarkerTracker{s}, std::invalid_argument);
  s = {};
  s.full_search_interval = 0;
  EXPECT_THROW(at::MarkerTracker{s}, std::invalid_argument);
  s = {};
  s.expected_ids = {50};
  EXPECT_THROW(at::MarkerTracker{s}, std::invalid_argument);
  at::MarkerTracker tracker({});
  EXPECT_THROW(tracker.process(cv::Mat(), 0, 0), std::invalid_argument);
  EXPECT_NO_THROW(tracker.process(cv::Mat(100, 100, CV_8UC3, cv::Scalar::all(90)), 0, 0));
  EXPECT_THROW(tracker.process(cv::Mat(120, 100, CV_8UC1, cv::Scalar(90)), 1, 0), std::invalid_argument);
  EXPECT_THROW(tracker.process(cv::Mat(100, 100, CV_16UC1), 2, 0), std::invalid_argument);
}

namespace {

struct OccluderCase {
  const char* name;
  int grey;          // the occluder's grey level (paper-like or ink-like)
  double angle_rad;  // the occluder's rotation against the marker
};

class OccludedMarker : public ::testing::TestWithParam<OccluderCase> {};

}  // namespace

// A patch sweeps across a marker from the right, edge by edge, in sub-pixel steps: in every position the
// marker is either reported within 0.2 px of the truth or not at all.
TEST_P(OccludedMarker, IsMissingOrRightNeverWrong) {
  const OccluderCase oc = GetParam();
  auto dict = at::MarkerDictionary::byName("4x4_50");
  int reported = 0, wrong = 0, positions = 0;
  double worst = 0;
  for (double reach = 0; reach <= 40; reach += 1.37) {
    at::MarkerTracker tracker({});  // fresh: every position is a first detection
    sim::PlanarPattern marker = trackingtest::arucoAt(dict, 8, {150.3, 120.6}, 56, 0.15);
    sim::PlanarPattern patch;
    patch.cells = cv::Mat(1, 1, CV_8UC1, cv::Scalar(oc.grey >= 128 ? 255 : 0));
    patch.paper = oc.grey, patch.ink = oc.grey;
    patch.quiet_zone_cells = 0;
    const double left =
        150.3 + 28 + 12 - reach;  // the patch's left edge, from clear of the margin to deep inside
    const double c = std::cos(oc.angle_rad), s = std::sin(oc.angle_rad);
    const cv::Point2d o(left, 120.6);
    const double w = 80, h = 120;
    const double ux[4] = {0, w, w, 0}, uy[4] = {-h / 2, -h / 2, h / 2, h / 2};
    for (int i = 0; i < 4; ++i)
      patch.corners_px[i] = o + cv::Point2d(c * ux[i] - s * uy[i], s * ux[i] + c * uy[i]);
    sim::RenderOptions ro;
    ro.seed = 40 + positions;
    auto f = sim::renderPatterns({320, 240}, {marker, patch}, ro);
    auto got = byId(tracker.process(f.image, 0, 0));
    ++positions;
    if (!got.count(8)) continue;
    ++reported;
    double e = cv::norm(got[8].centre_px - f.truth[0].centre_px);
    worst = std::max(worst, e);
    if (e > 0.2) ++wrong;
  }
  std::printf("%s occluder: %d of %d positions reported, worst error %.3f px\n", oc.name, reported, positions,
              worst);
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(reported, 0);          // clear of the marker it is found ...
  EXPECT_LT(reported, positions);  // ... and deep inside it is not
}

INSTANTIATE_TEST_SUITE_P(Occluders, OccludedMarker,
                         ::testing::Values(OccluderCase{"light", 235, 0.0},
                                           OccluderCase{"light_tilted", 235, 0.25},
                                           OccluderCase{"dark", 20, 0.0},
                                           OccluderCase{"dark_tilted", 20, -0.2},
                                           OccluderCase{"grey", 128, 0.1}),
                         [](const auto& info) { return std::string(info.param.name); });
