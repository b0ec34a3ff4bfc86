// Online detection of fold events (a cell of a fold row snapping) in the force of a row compressed at
// constant speed, sample by sample as the gauge delivers them. What counts as a fold, and why: README.md.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

namespace metabench::analysis {

// Thresholds of the detector. A field left at 0 where an automatic rule is given takes that rule. Every
// field must be finite and >= 0, sustain_samples >= 1 (the FoldDetector constructor throws
// std::invalid_argument naming the field otherwise).
struct FoldDetectorSettings {
  // Smallest fall below the peak that counts as a fold. 0 = automatic: the largest of
  // drop_noise_factor × noiseN(), drop_peak_fraction × the peak, and min_drop_floor_n.
  double min_drop_n = 0;
  double drop_noise_factor = 8;     // noise cannot fake a fall this many noise sd deep for several samples
  double drop_peak_fraction = 0.1;  // a snap sheds most of the force (to ~30 % in sim::FoldRowModel)
  // Never count a fall smaller than this, whatever the noise estimate says (a noise-free or coarsely
  // quantised record estimates zero noise). Also the least deviation the spike filter acts on.
  double min_drop_floor_n = 0.02;
  // A snap is fast: the force must fall by the minimum drop within max_drop_s of the peak (and always may
  // take 3 samples). A slower fall (relaxation at a hold, a rounded maximum, drift) is not a fold. Raise it
  // for a gauge whose low-pass filter smears the snap.
  double max_drop_s = 0.05;
  // The force must stay below peak − minimum drop for at least sustain_samples samples spanning at least
  // sustain_s before the fold is confirmed (and returned by add()).
  double sustain_s = 0.02;
  int sustain_samples = 3;
  // After a fold the detector looks for the next one only once the force has risen this far above the
  // lowest force since the fold. 0 = automatic: the larger of drop_noise_factor × noiseN() and
  // min_drop_floor_n. Relaxation sag and noise in the valley therefore give no second event.
  double rearm_rise_n = 0;
  // A sample farther than max(spike_noise_factor × noiseN(), min_drop_floor_n) from the median of itself
  // and its two neighbours is a one-sample spike, and the detector uses that median in its place; except a
  // sample above both neighbours that continues the line through the two samples before it (the top of a
  // steep rise).
  double spike_noise_factor = 5;
};

// A confirmed fold. add() returns it when confirmed, with force_after_n and drop_n as far as the valley has
// been seen by then; the entry in folds() keeps being updated until the force has risen clearly again.
struct DetectedFold {
  double t_s;            // time of the peak before the drop
  double force_n;        // the peak force just before the drop (the fold force; spikes removed)
  double position_mm;    // compression at the peak
  double force_after_n;  // the lowest force after the drop, before the force rises again
  double drop_n;         // force_n − force_after_n
};

// Feeds on (time, compression, force) samples and reports each fold once it is sure of it.
//
// Per sample: O(1) amortised, no allocation once the internal buffers have reached their size (the
// buffer of pre-fold points is reserved up front and released at the first fold). Samples are judged
// with their successor (the spike filter needs both neighbours), so the detector runs one sample behind
// and the very first and last samples serve only as neighbours. The noise estimate must have seen 16
// samples before any fold can be detected.
//
// Threads: one thread at a time per instance; const methods may be called concurrently with each other.
class FoldDetector {
 public:
  // Throws std::invalid_argument naming the field of a setting out of range.
  explicit FoldDetector(FoldDetectorSettings s = {});

  // The next sample: t_s non-decreasing from call to call (precondition), compression from contact in mm,
  // force in N (compression positive). A sample with a non-finite value is ignored (a gauge dropout).
  // Returns the fold that this sample confirms, else nullopt. Typical delay after the peak: the fall plus
  // the sustain time plus one sample.
  std::optional<DetectedFold> add(double t_s, double position_mm, double force_n);

  // Every confirmed fold, in order.
  const std::vector<DetectedFold>& folds() const { return folds_; }

  // The running noise sd of the force in N: 1.4826 × median |second difference| / √6 over the last 512
  // samples seen while the detector was looking for a fold (so the snaps and valleys stay out of it).
  // Second differences cancel the constant slope of a ramp; the median ignores spikes and kinks. 0 until
  // 16 samples have been seen.
  double noiseN() const { return noise_n_; }

  // Stiffness before the first fold: the least-squares slope of force over compression of the samples up
  // to the first fold's peak whose force lies between 20 % and 80 % of the fold force. Before the first fold
  // it is provisional, with the highest force so far in place of the fold force. NaN with fewer than 5 such
  // samples or no spread in compression. Before the first fold it costs O(stored points) per call.
  double prefoldStiffnessNPerMm() const;

  const FoldDetectorSettings& settings() const { return s_; }

 private:
  struct Point {
    long index;  // count of judged samples before this one
    double t_s;
    double position_mm;
    double force_n;  // spike-filtered
  };
  enum class State { kWarmup, kArmed, kAfterFold };

  std::optional<DetectedFold> judge(const Point& p, double second_difference_n);
  void pushNoise(double second_difference_n);
  void storePrefold(const Point& p);
  double minDropN(double peak_n) const;
  double rearmRiseN() const;
  void windowPush(const Point& p);
  void windowClear() { window_head_ = window_size_ = 0; }
  const Point& windowFront() const { return window_[window_head_]; }
  double stiffnessUpTo(double t_max_s, double reference_force_n) const;

  FoldDetectorSettings s_;
  State state_ = State::kWarmup;
  std::vector<DetectedFold> folds_;

  // The last three raw samples (t, x, f); raw_count_ of them are valid.
  double raw_t_[3] = {}, raw_x_[3] = {}, raw_f_[3] = {};
  long raw_count_ = 0;
  long judged_ = 0;
  double filtered_[2] = {};  // the filtered forces of the last two judged samples

  // Noise: a ring of |second differences| and a scratch copy for the median.
  std::vector<double> noise_ring_, noise_scratch_;
  long noise_count_ = 0;
  double noise_n_ = 0;

  // Sliding maximum of the filtered force over the fall window: a ring buffer used as a monotonic deque
  // (force decreasing from head to tail); grows by doubling when a window holds more samples than it.
  std::vector<Point> window_;
  std::size_t window_head_ = 0, window_size_ = 0;

  // A fall in progress, not yet sustained long enough.
  bool candidate_ = false;
  Point candidate_peak_{};
  double candidate_drop_n_ = 0;
  double candidate_first_t_s_ = 0;
  int candidate_count_ = 0;
  double candidate_low_n_ = 0;

  double valley_n_ = 0;  // lowest force since the last fold

  // Points before the first fold for the stiffness, thinned by 2 whenever the buffer is full.
  std::vector<Point> prefold_;
  long prefold_seen_ = 0;
  long prefold_stride_ = 1;
  double prefold_peak_n_ = 0;
  double prefold_stiffness_ = 0;  // fixed at the first fold
};

// A recording analysed after the fact: feeds every sample in order to a FoldDetector and returns its
// folds. Throws std::invalid_argument if the three vectors differ in length, or for bad settings.
std::vector<DetectedFold> detectFolds(const std::vector<double>& t_s, const std::vector<double>& position_mm,
                                      const std::vector<double>& force_n, FoldDetectorSettings s = {});

}  // namespace metabench::analysis
