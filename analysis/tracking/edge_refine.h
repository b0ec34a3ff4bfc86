// Sub-pixel marker outlines from the four border edges: many edge samples along each side, a robust line per
// side, corners where adjacent lines meet, centre where the diagonals meet.
//
// Each edge sample is the location of the dark-to-light step along the edge normal, found from the area under
// the normalised intensity profile (exact for any symmetric blur, unlike a gradient-peak parabola, whose bias
// depends on the sub-pixel phase). Pixel convention: OpenCV's (centre of the top-left pixel at (0, 0)).
#pragma once

#include <array>
#include <string>

#include <opencv2/core.hpp>

namespace metabench::analysis::tracking {

struct RefineSettings {
  double min_contrast = 20;       // grey levels between ink and paper below which a profile is not an edge
  double min_edge_support = 0.7;  // fraction of an edge's samples that must agree with its line
  double max_line_rms_px = 0.35;  // scatter of the agreeing samples about the line
  double max_shift_px = 6;        // how far the outline may move from the start (prediction error budget)
  int iterations = 3;             // re-centred fine passes after the coarse one
};

struct RefinedMarker {
  bool ok = false;
  std::string reject_reason;             // set when !ok: which edge failed and why
  std::array<cv::Point2d, 4> corners{};  // same order as the start corners
  cv::Point2d centre;                    // intersection of the diagonals
  double ink = 0, paper = 0;             // median grey levels inside / outside the border
  double min_support = 0;                // worst edge's fraction of agreeing samples
  double line_rms_px = 0;                // worst edge's scatter
  double side_px = 0;                    // mean side length
};

// Refines the outline of a square marker of `grid_cells` cells per side (data bits plus the black border),
// starting from `start` (corners in marker order). Preconditions: grey is CV_8UC1; start is roughly the
// marker's outline (within max_shift_px). Returns ok = false with a reason when an edge lacks consistent
// support (occluded, out of the image, no contrast) rather than a position pulled away by whatever covers it.
// With `pattern` (the marker's cells, see MarkerDictionary::pattern) the black border is also checked to be
// one cell wide next to every white data cell, which rejects a light occluder lying over part of the border.
// Pure function; thread-safe.
RefinedMarker refineMarkerEdges(const cv::Mat& grey, const std::array<cv::Point2d, 4>& start, int grid_cells,
                                const RefineSettings& settings = {}, const cv::Mat* pattern = nullptr);

// Counts cells whose sampled grey level disagrees with `pattern` (gridCells x gridCells, 0/255) when the
// marker occupies `corners` (marker order); the threshold is midway between `ink` and `paper`. Cells partly
// outside the image count as mismatches.
int countCellMismatches(const cv::Mat& grey, const std::array<cv::Point2d, 4>& corners,
                        const cv::Mat& pattern, double ink, double paper);

// Bilinear grey level at (x, y) in OpenCV's convention. Precondition: 0 <= x <= cols - 1, 0 <= y <= rows - 1.
double sampleBilinear(const cv::Mat& grey, double x, double y);

// Intersection of the diagonals of a quadrilateral (corners in order).
cv::Point2d quadCentre(const std::array<cv::Point2d, 4>& corners);

}  // namespace metabench::analysis::tracking
