// Renders printed fiducial markers into a grey camera image and reports the exact ground truth it drew.
//
// Pixel convention (the same as OpenCV's): the centre of the top-left pixel is (0, 0), so pixel (i, j) covers
// [i - 0.5, i + 0.5] x [j - 0.5, j + 0.5] and an image of width W spans [-0.5, W - 0.5]. Every position given
// to or returned by the renderer uses it. A pixel's value is the area integral of the scene over its square
// (supersampled at the pixel's sub-cell centres), then blurred, lit, noised and quantised to 8 bits.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace metabench::sim {

// One planar pattern in the scene: a grid of cells (CV_8UC1, 0 = black ink, 255 = white paper), mapped to the
// image by the homography that takes the pattern's unit square [0,1]^2 to `corners_px` (pattern top-left,
// top-right, bottom-right, bottom-left). For an ArUco marker the grid holds its black border cells as well,
// and `quiet_zone_cells` of white paper are drawn around it (the printed white margin).
struct PlanarPattern {
  int id = -1;    // reported in the ground truth; -1 for anonymous patches (occluders, boards)
  cv::Mat cells;  // CV_8UC1, at least 1 x 1
  std::array<cv::Point2d, 4> corners_px;
  double quiet_zone_cells = 1.0;  // white margin around the grid, in cells (0: none)
  int ink = 20;                   // grey level of black ink under unit illumination
  int paper = 235;                // grey level of white paper under unit illumination
};

// A filled polygon drawn over every pattern: a part of the scene in front of the markers (a member of the
// specimen). Any simple polygon, convex or not (even-odd rule), vertices in image pixels, area-sampled like
// the patterns' cell edges.
struct FilledPolygon {
  std::vector<cv::Point2d> vertices_px;  // >= 3, finite
  int grey = 40;                         // grey level under unit illumination
};

struct RenderOptions {
  int supersample = 8;         // samples per pixel side where a pixel straddles a cell boundary (>= 1)
  double blur_sigma_px = 0.7;  // Gaussian optics blur (0: none)
  double noise_sigma = 2.5;    // additive Gaussian sensor noise in grey levels (0: none)
  double background = 110;     // grey level of the scene behind the patterns
  // Illumination: value *= gain * (1 + gain_x * (x / W - 0.5) + gain_y * (y / H - 0.5)).
  double gain = 1.0;
  double gain_x = 0.0;
  double gain_y = 0.0;
  std::uint64_t seed = 1;  // noise seed: the same seed and scene give the same image
};

// What was drawn for one pattern with id >= 0.
struct MarkerTruth {
  int id = -1;
  std::array<cv::Point2d, 4> corners_px;  // the grid's outer corners (for a marker: the black square's)
  cv::Point2d centre_px;                  // the intersection of the diagonals = the image of the grid centre
  // Fraction of the grid plus its quiet zone not covered by patterns drawn after it or by the polygons
  // (1 = fully visible, 0 = wholly covered), counted over the pixel centres it covers inside the image.
  double visible_fraction = 1.0;
  bool inside_image = true;  // all of the grid and its quiet zone inside the image
};

struct RenderedFrame {
  cv::Mat image;  // CV_8UC1
  std::vector<MarkerTruth> truth;
};

// Draws `patterns` in order (later ones cover earlier ones), then `polygons` over them in order.
// Preconditions: size positive, every pattern has a non-empty CV_8UC1 grid and a convex, non-degenerate
// quadrilateral, every polygon at least 3 finite vertices. Throws std::invalid_argument otherwise.
// Thread-safe (no shared state).
RenderedFrame renderPatterns(cv::Size size, const std::vector<PlanarPattern>& patterns,
                             const RenderOptions& options, const std::vector<FilledPolygon>& polygons = {});

// The intersection of the diagonals of a quadrilateral (TL, TR, BR, BL): its projective centre.
cv::Point2d diagonalIntersection(const std::array<cv::Point2d, 4>& corners);

}  // namespace metabench::sim
