// The `fold` test method: a row of fold cells compressed from contact at constant speed until every cell has
// folded (and the force has risen past a stop force) or the row's maximum compression, then released. Folds
// are detected online, stored as events of kind `fold`, attributed to cells (by the camera where one tracks
// the cells' markers, else by the predicted order) and compared with the model's prediction.
#pragma once

#include <mutex>
#include <vector>

#include "analysis/fold/fold_detector.h"
#include "daemon/methods/method.h"

namespace metabench::daemon {

class FoldMethod final : public Method {
 public:
  std::string name() const override { return "fold"; }
  std::string summary() const override {
    return "fold row compressed until every cell has folded: fold forces, compressions, order, stiffness";
  }
  const std::vector<sim::ParamSpec>& params() const override;
  Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given, Bench& bench) const override;
  void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
             const ResumePoint* resume) const override;
  std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                 const RunSamples& samples) const override;
  std::unique_ptr<RunObserver> observer(const SpecimenInfo& specimen,
                                        const Prepared& prepared) const override;
  RecordingAnalysis analyseRecording(const SpecimenInfo& specimen, const RunSamples& samples) const override;
  // A live run: along its frozen compression_mm and stop_force_n, as prepare() predicted it; an imported
  // one: as analyseRecording() (and foldResultsAnalysis()) did, the stop force from the new prediction.
  Repredicted repredict(const SpecimenInfo& specimen, const nlohmann::json& params,
                        bool imported) const override;
};

// A fold as the results report it: the detector's fold plus the cell it is attributed to.
struct AttributedFold {
  analysis::DetectedFold fold;
  int cell = -1;
  bool by_camera = false;
};

// What the fold observer decides with (from the resolved parameters and the prediction).
struct FoldCriteria {
  std::size_t cells = 0;
  double stop_force_n = 0;           // with every cell folded, the push ends once the force is past this
  std::vector<int> predicted_order;  // predicted cell of the 1st, 2nd, ... fold
  int marker_id_base = 10;           // the marker on cell k has id marker_id_base + k
  analysis::FoldDetectorSettings detector;
};

// Attributes folds to cells from tracked markers: for each fold in turn, the marker (of a cell not attributed
// yet) that moved most across the stage axis between the fold and the next one (at most `window_s` later)
// is the cell that folded; a fold without two frames of some marker in its window keeps the predicted
// cell. `tracks` in time order.
std::vector<AttributedFold> attributeFolds(const std::vector<analysis::DetectedFold>& folds,
                                           const std::vector<TrackRecord>& tracks, const FoldCriteria& c,
                                           double window_s = 1.0);

// The result rows of a fold sequence ("measured", "predicted" or "sim_truth"): fold_count, fold_K_force_n,
// fold_K_position_mm, fold_K_cell for K = 1..max(folds, pad_to), stiffness_n_per_mm, order_matches (1 when
// the cells come in `predicted_order`).
std::vector<ResultRow> foldRows(const std::vector<AttributedFold>& folds, double stiffness_n_per_mm,
                                const std::vector<int>& predicted_order, const std::string& source,
                                std::size_t pad_to);

// Folds measured elsewhere without samples (a published dataset: forces, perhaps compressions, the cells):
// the measured result rows as a live run stores them (fold_count, fold_K_*, stiffness_n_per_mm null,
// order_matches), beside the prediction for `specimen` as analyseRecording() makes it. Throws MethodError
// for a specimen that is not a fold row or a fold whose cell the row has not.
RecordingAnalysis foldResultsAnalysis(const SpecimenInfo& specimen, const std::vector<AttributedFold>& folds);

// Sees every push sample, detects the folds online and ends the push once every cell has folded and the
// force is past the stop force.
class FoldObserver final : public RunObserver {
 public:
  explicit FoldObserver(FoldCriteria criteria);
  void onSample(const SampleRecord& s) override;
  CycleEnd onCycleEnd(std::int32_t, double) override { return {}; }
  nlohmann::json state() const override { return nlohmann::json::object(); }
  void restore(const nlohmann::json&) override {}
  std::vector<ResultRow> results() const override;
  void takeEvents(std::vector<EventRecord>& out) override;
  bool endStep() const override;
  void onTracks(const TrackRecord* rows, std::size_t n) override;

  // The folds, attributed (camera where tracks allow).
  std::vector<AttributedFold> folds() const;

 private:
  FoldCriteria c_;
  analysis::FoldDetector detector_;
  std::vector<EventRecord> pending_;
  double last_force_n_ = 0;
  double valley_n_ = 0;  // the lowest force since the last fold
  mutable std::mutex tracks_mutex_;
  std::vector<TrackRecord> tracks_;
};

}  // namespace metabench::daemon
