// Umeyama similarity alignment with the reflection guarded, and the path errors after it.
#include "sim/mechanism/align.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/LU>
#include <Eigen/SVD>

namespace metabench::sim::mechanism {

namespace {
void requireSameSize(std::size_t a, std::size_t b, const char* what) {
  if (a != b)
    throw std::invalid_argument(std::string(what) + ": point sets of different sizes (" + std::to_string(a) +
                                " and " + std::to_string(b) + ")");
}
}  // namespace

double Similarity::angleRad() const {
  return std::atan2(rotation(1, 0), rotation(0, 0));
}

Similarity alignSimilarity(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to) {
  requireSameSize(from.size(), to.size(), "alignSimilarity");
  Similarity t;
  if (from.empty()) return t;
  const double n = static_cast<double>(from.size());
  Eigen::Vector2d mf = Eigen::Vector2d::Zero(), mt = Eigen::Vector2d::Zero();
  for (std::size_t k = 0; k < from.size(); ++k) mf += from[k], mt += to[k];
  mf /= n, mt /= n;
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();  // (1/n) sum (to - mt)(from - mf)^T
  double varFrom = 0;
  for (std::size_t k = 0; k < from.size(); ++k) {
    cov += (to[k] - mt) * (from[k] - mf).transpose();
    varFrom += (from[k] - mf).squaredNorm();
  }
  cov /= n, varFrom /= n;
  if (from.size() < 2 || !(varFrom > 0)) {
    t.translation = mt - mf;
    return t;
  }
  // Umeyama (1991): R = U S V^T with S = diag(1, sign(det U det V)), c = tr(D S) / var(from). S is what
  // keeps R a rotation where the best orthogonal map would mirror the set.
  const Eigen::JacobiSVD<Eigen::Matrix2d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix2d u = svd.matrixU(), v = svd.matrixV();
  const Eigen::Vector2d sigma = svd.singularValues();
  Eigen::Vector2d s(1, 1);
  if (u.determinant() * v.determinant() < 0) s(1) = -1;
  t.rotation = u * s.asDiagonal() * v.transpose();
  t.scale = sigma.dot(s) / varFrom;
  t.translation = mt - t.scale * (t.rotation * mf);
  return t;
}

double rms(const Similarity& t, const std::vector<Eigen::Vector2d>& from,
           const std::vector<Eigen::Vector2d>& to) {
  requireSameSize(from.size(), to.size(), "rms");
  if (from.empty()) return 0;
  double sum = 0;
  for (std::size_t k = 0; k < from.size(); ++k) sum += (t.apply(from[k]) - to[k]).squaredNorm();
  return std::sqrt(sum / static_cast<double>(from.size()));
}

double rms(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b) {
  return rms(Similarity{}, a, b);
}

PathComparison comparePaths(const std::vector<std::vector<Eigen::Vector2d>>& predicted,
                            const std::vector<std::vector<Eigen::Vector2d>>& measured) {
  requireSameSize(predicted.size(), measured.size(), "comparePaths (markers)");
  std::vector<Eigen::Vector2d> from, to;
  for (std::size_t m = 0; m < predicted.size(); ++m) {
    requireSameSize(predicted[m].size(), measured[m].size(), "comparePaths (samples of a marker)");
    from.insert(from.end(), predicted[m].begin(), predicted[m].end());
    to.insert(to.end(), measured[m].begin(), measured[m].end());
  }
  PathComparison out;
  out.alignment = alignSimilarity(from, to);
  double sum = 0;
  std::size_t count = 0;
  for (std::size_t m = 0; m < predicted.size(); ++m) {
    double markerSum = 0;
    for (std::size_t k = 0; k < predicted[m].size(); ++k) {
      const double e2 = (out.alignment.apply(predicted[m][k]) - measured[m][k]).squaredNorm();
      markerSum += e2;
      out.path_max_mm = std::max(out.path_max_mm, std::sqrt(e2));
    }
    sum += markerSum;
    count += predicted[m].size();
    out.marker_rms_mm.push_back(
        predicted[m].empty() ? 0 : std::sqrt(markerSum / static_cast<double>(predicted[m].size())));
  }
  out.path_rms_mm = count ? std::sqrt(sum / static_cast<double>(count)) : 0;
  return out;
}

}  // namespace metabench::sim::mechanism
