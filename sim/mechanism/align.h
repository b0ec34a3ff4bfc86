// Similarity alignment of point sets (Umeyama with scale, no reflection) and the path errors after it, shared
// by the virtual mechanism's truth and the motion method's comparison of tracked with predicted paths.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace metabench::sim::mechanism {

// to ≈ scale · rotation · from + translation, rotation a proper rotation (det +1).
struct Similarity {
  double scale = 1;
  Eigen::Matrix2d rotation = Eigen::Matrix2d::Identity();
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();

  Eigen::Vector2d apply(const Eigen::Vector2d& p) const { return scale * (rotation * p) + translation; }
  double angleRad() const;
};

// The least-squares similarity from `from` to `to` (point k to point k), Umeyama's closed form. A reflection
// is never returned: where the best orthogonal map would be one (a mirrored set), the rotation is the best
// proper one (the SVD's last singular direction flipped), and the fit is worse rather than mirrored.
// Degenerate input: fewer than 2 points, or all `from` points equal, gives scale 1, no rotation and the
// translation of the centroids. Throws std::invalid_argument if the sizes differ.
Similarity alignSimilarity(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to);

// sqrt(mean |t(from_k) − to_k|^2) (0 for empty sets); throws std::invalid_argument if the sizes differ.
double rms(const Similarity& t, const std::vector<Eigen::Vector2d>& from,
           const std::vector<Eigen::Vector2d>& to);
// The same without a transformation.
double rms(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b);

// Paths of several markers compared after one joint similarity: predicted[m][k] and measured[m][k] are marker
// m at sample k, both sampled at the same handle positions (so point k of one is paired with point k of the
// other). All points of all markers are aligned together (predicted -> measured), so `alignment.scale` is the
// print's scale relative to the prediction; errors are then per marker in the measured frame.
struct PathComparison {
  Similarity alignment;
  std::vector<double> marker_rms_mm;  // per marker, same order
  double path_rms_mm = 0;             // over all points of all markers
  double path_max_mm = 0;             // largest single point error
};
// Throws std::invalid_argument if the marker counts or a marker's sample counts differ.
PathComparison comparePaths(const std::vector<std::vector<Eigen::Vector2d>>& predicted,
                            const std::vector<std::vector<Eigen::Vector2d>>& measured);

}  // namespace metabench::sim::mechanism
