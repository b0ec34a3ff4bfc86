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
    if (!present) EXPECT_EQ(got.count(2), 0u) << "frame " << i;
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
