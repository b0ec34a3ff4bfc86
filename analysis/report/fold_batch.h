// The table and picture of a batch of fold-row tests (`metabench batch fold`): per specimen its folds
// measured and predicted, and a picture of every measured fold force over its prediction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace metabench::analysis {

struct FoldBatchFold {
  double force_n;      // NaN when missing
  double position_mm;  // NaN when missing
  int cell;            // -1 when missing
};

struct FoldBatchEntry {
  std::int64_t specimen_id = 0;
  std::string label;
  std::int64_t run_id = 0;  // 0: not run
  std::string state;        // completed, failed, refused, ...
  std::vector<double> hinge_thickness_mm;
  std::vector<FoldBatchFold> measured, predicted;                    // in order of occurrence
  double stiffness_measured_n_per_mm, stiffness_predicted_n_per_mm;  // NaN when missing
  int order_matches = -1;                                            // 1, 0, or -1 when not measured
};

// Markdown: one row per specimen (hinges, folds measured/predicted, order, worst force error), then one
// row per fold (K, cell measured/predicted, force measured/predicted and error %, compression).
std::string foldBatchMarkdown(const std::vector<FoldBatchEntry>& entries);
// CSV: one row per fold of every specimen (a specimen without folds gets one row with empty fold columns).
std::string foldBatchCsv(const std::vector<FoldBatchEntry>& entries);
// The picture (900 × 640 px): measured over predicted fold force, one point per fold, the line of equality
// and a ±15 % band; points whose measured cell differs from the predicted one are drawn hollow.
std::string foldBatchSvg(const std::vector<FoldBatchEntry>& entries, const std::string& title);
// The same picture as SVG or PNG, by the extension of `path` (draw::writePicture's rules and errors).
void writeFoldBatchPicture(const std::vector<FoldBatchEntry>& entries, const std::string& title,
                           const std::string& path);

}  // namespace metabench::analysis
