// Camera driver over OpenCV's VideoCapture: a V4L2 device (index or /dev/videoN), a video file, an image
// sequence ("frame_%04d.png") or a stream URL.
//
// Timestamps: files and image sequences carry media time (CAP_PROP_POS_MSEC, else index / fps) in
// Frame::t.mono_s; live sources are stamped with the bench clock at grab (V4L2: the driver's buffer
// timestamps, anchored to the bench clock at the first frame, when the backend reports them). Live sources
// are read by a background thread that keeps only the newest frame (V4L2 queues several), so grab() returns a
// fresh frame or kTimeout; frame indices then count frames delivered by the device, so a gap in them shows
// frames that were dropped.
#pragma once

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <opencv2/videoio.hpp>

#include "drivers/camera.h"
#include "drivers/registry.h"

namespace metabench::drivers {

enum class VideoSourceKind { kDevice, kFile, kImageSequence, kStream };
const char* videoSourceKindName(VideoSourceKind kind);
// How a `source` string is read: digits or /dev/video* -> device, "://" -> stream, '%' -> image sequence,
// anything else -> file.
VideoSourceKind classifyVideoSource(const std::string& source);

struct VideoCameraConfig {
  std::string source;
  int width = 0;  // requested resolution (0: backend default); devices only
  int height = 0;
  double fps = 0;  // requested frame rate (0: default); for files the nominal rate when unknown
  std::optional<double> exposure;  // backend units (V4L2: 100 us steps); unset = auto exposure
  double timeout_s = 2.0;          // grab() waits this long for a live frame
  bool grey = false;               // deliver CV_8UC1 instead of BGR
};

class VideoCamera final : public Camera {
 public:
  VideoCamera(std::string role, VideoCameraConfig config, sim::Clock& clock);
  ~VideoCamera() override;

  // Errors: kNotReady (closed), kIo "end of stream" after the last frame of a file, kIo when the device stops
  // delivering, kTimeout when a live source has no new frame within timeout_s.
  Result<Frame> grab() override;
  cv::Size resolution() const override;
  double frameRateHz() const override;
  // Devices and streams are stamped on the bench clock (V4L2 buffer times anchored to it, else the grab);
  // files and image sequences carry their own presentation times.
  bool stampsOnBenchClock() const override {
    return kind_ == VideoSourceKind::kDevice || kind_ == VideoSourceKind::kStream;
  }
  // Frames the source reports (files; -1 when unknown or live).
  long long frameCount() const { return frame_count_; }

 protected:
  void doOpen() override;  // throws DeviceSetupError naming the source when it cannot be opened
  void doClose() noexcept override;

 private:
  void readerLoop();
  Result<Frame> grabDirect();

  VideoCameraConfig config_;
  VideoSourceKind kind_;
  sim::Clock& clock_;
  cv::VideoCapture cap_;
  cv::Size size_;
  double fps_ = 0;
  long long frame_count_ = -1;
  long long next_index_ = 0;

  // Live sources: newest frame from the reader thread.
  std::thread reader_;
  std::atomic<bool> stop_{false};
  std::mutex mutex_;
  std::condition_variable cv_;
  std::optional<Frame> latest_;
  bool reader_failed_ = false;
  double device_offset_s_ = 0;  // device timestamp -> bench clock (reader thread only)
  double last_device_s_ = 0;
  std::string reader_error_;
};

std::unique_ptr<Device> createVideoCamera(const std::string& role, config::Section& options,
                                          const DriverContext& ctx);

}  // namespace metabench::drivers
