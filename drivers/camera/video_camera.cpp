// VideoCapture camera driver (see video_camera.h).
#include "drivers/camera/video_camera.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>

#include <opencv2/imgproc.hpp>

namespace metabench::drivers {

const char* videoSourceKindName(VideoSourceKind kind) {
  switch (kind) {
    case VideoSourceKind::kDevice:
      return "device";
    case VideoSourceKind::kFile:
      return "file";
    case VideoSourceKind::kImageSequence:
      return "image-sequence";
    case VideoSourceKind::kStream:
      return "stream";
  }
  return "?";
}

VideoSourceKind classifyVideoSource(const std::string& s) {
  if (!s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); }))
    return VideoSourceKind::kDevice;
  if (s.rfind("/dev/video", 0) == 0) return VideoSourceKind::kDevice;
  if (s.find("://") != std::string::npos) return VideoSourceKind::kStream;
  if (s.find('%') != std::string::npos) return VideoSourceKind::kImageSequence;
  return VideoSourceKind::kFile;
}

VideoCamera::VideoCamera(std::string role, VideoCameraConfig config, sim::Clock& clock)
    : Camera(std::move(role), "video"),
      config_(std::move(config)),
      kind_(classifyVideoSource(config_.source)),
      clock_(clock) {}

VideoCamera::~VideoCamera() {
  close();
}

void VideoCamera::doOpen() {
  const std::string& src = config_.source;
  if (src.empty()) throw DeviceSetupError(name() + ": no video source given");
  bool ok = false;
  if (kind_ == VideoSourceKind::kDevice) {
    bool digits = std::all_of(src.begin(), src.end(), [](unsigned char c) { return std::isdigit(c); });
    ok = digits ? cap_.open(std::stoi(src), cv::CAP_V4L2) : cap_.open(src, cv::CAP_V4L2);
  } else {
    if (kind_ == VideoSourceKind::kFile && !std::filesystem::exists(src))
      throw DeviceSetupError(name() + ": video file '" + src + "' does not exist");
    ok = cap_.open(src, kind_ == VideoSourceKind::kImageSequence ? cv::CAP_IMAGES : cv::CAP_ANY);
  }
  if (!ok || !cap_.isOpened())
    throw DeviceSetupError(name() + ": OpenCV cannot open " + videoSourceKindName(kind_) + " '" + src +
                           "' (unreadable, unsupported format or no such device)");
  if (kind_ == VideoSourceKind::kDevice) {
    // Requests only: the backend may pick the nearest mode; resolution() reports what it chose.
    if (config_.width > 0) cap_.set(cv::CAP_PROP_FRAME_WIDTH, config_.width);
    if (config_.height > 0) cap_.set(cv::CAP_PROP_FRAME_HEIGHT, config_.height);
    if (config_.fps > 0) cap_.set(cv::CAP_PROP_FPS, config_.fps);
    if (config_.exposure) {
      cap_.set(cv::CAP_PROP_AUTO_EXPOSURE, 1);  // V4L2: 1 = manual
      cap_.set(cv::CAP_PROP_EXPOSURE, *config_.exposure);
    }
    cap_.set(cv::CAP_PROP_BUFFERSIZE, 1);
  }
  size_ = {static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_WIDTH)),
           static_cast<int>(cap_.get(cv::CAP_PROP_FRAME_HEIGHT))};
  fps_ = cap_.get(cv::CAP_PROP_FPS);
  if (!(fps_ > 0 && fps_ < 10000)) fps_ = config_.fps;
  double count = cap_.get(cv::CAP_PROP_FRAME_COUNT);
  frame_count_ = (kind_ == VideoSourceKind::kFile || kind_ == VideoSourceKind::kImageSequence) && count > 0
                     ? static_cast<long long>(count)
                     : -1;
  next_index_ = 0;
  if (kind_ == VideoSourceKind::kDevice || kind_ == VideoSourceKind::kStream) {
    stop_ = false;
    reader_failed_ = false;
    device_offset_s_ = 0, last_device_s_ = 0;
    latest_.reset();
    reader_ = std::thread([this] { readerLoop(); });
  }
}

void VideoCamera::doClose() noexcept {
  stop_ = true;
  cv_.notify_all();
  if (reader_.joinable()) reader_.join();
  try {
    cap_.release();
  } catch (...) {
  }
}

void VideoCamera::readerLoop() {
  cv::Mat img;
  long long index = 0;
  while (!stop_) {
    bool ok = false;
    try {
      ok = cap_.read(img);
    } catch (const cv::Exception& e) {
      std::lock_guard lock(mutex_);
      reader_failed_ = true;
      reader_error_ = e.what();
      break;
    }
    if (!ok || img.empty()) {
      std::lock_guard lock(mutex_);
      reader_failed_ = true;
      reader_error_ = "the source stopped delivering frames";
      break;
    }
    Frame f;
    f.t = {clock_.now_s(), clock_.wall_ms()};  // stamped at grab, before any conversion
    // V4L2 reports the driver's buffer timestamp (ms) as CAP_PROP_POS_MSEC: when it is there and advancing,
    // use it for the spacing of frames, anchored to the bench clock at the first frame.
    if (kind_ == VideoSourceKind::kDevice) {
      double dev_s = cap_.get(cv::CAP_PROP_POS_MSEC) * 1e-3;
      if (dev_s > 0 && dev_s > last_device_s_) {
        if (device_offset_s_ == 0) device_offset_s_ = f.t.mono_s - dev_s;
        double t = dev_s + device_offset_s_;
        if (std::abs(t - f.t.mono_s) < 1.0) f.t.mono_s = t;  // ignore clocks that do not match ours
        last_device_s_ = dev_s;
      }
    }
    f.index = index++;
    if (config_.grey && img.channels() == 3)
      cv::cvtColor(img, f.image, cv::COLOR_BGR2GRAY);
    else
      f.image = img.clone();
    {
      std::lock_guard lock(mutex_);
      latest_ = std::move(f);  // older undelivered frames are dropped on purpose
    }
    cv_.notify_all();
  }
  cv_.notify_all();
}

Result<Frame> VideoCamera::grabDirect() {
  cv::Mat img;
  bool ok = false;
  try {
    ok = cap_.read(img);
  } catch (const cv::Exception& e) {
    return DeviceError{Errc::kIo, std::string("decode error: ") + e.what()};
  }
  if (!ok || img.empty()) {
    if (frame_count_ > 0 && next_index_ < frame_count_)
      return DeviceError{Errc::kIo, "cannot decode frame " + std::to_string(next_index_) + " of " +
                                        std::to_string(frame_count_) + " (file truncated or corrupt)"};
    return DeviceError{Errc::kIo, "end of stream"};
  }
  Frame f;
  double ms = cap_.get(cv::CAP_PROP_POS_MSEC);
  f.index = next_index_++;
  double t = fps_ > 0 ? f.index / fps_ : 0.0;
  if (kind_ == VideoSourceKind::kFile && ms > 0) t = ms * 1e-3;
  f.t = {t, clock_.wall_ms()};
  if (config_.grey && img.channels() == 3)
    cv::cvtColor(img, f.image, cv::COLOR_BGR2GRAY);
  else
    f.image = img;
  if (size_.area() == 0) size_ = f.image.size();
  return f;
}

Result<Frame> VideoCamera::grab() {
  if (auto s = requireReady(); !s) return s.error();
  if (!reader_.joinable()) return grabDirect();
  std::unique_lock lock(mutex_);
  bool got = cv_.wait_for(lock, std::chrono::duration<double>(config_.timeout_s),
                          [&] { return latest_.has_value() || reader_failed_ || stop_; });
  if (latest_) {
    Frame f = std::move(*latest_);
    latest_.reset();
    return f;
  }
  if (reader_failed_) return DeviceError{Errc::kIo, reader_error_};
  (void)got;
  return DeviceError{Errc::kTimeout, "no frame within " + std::to_string(config_.timeout_s) + " s"};
}

cv::Size VideoCamera::resolution() const {
  return size_;
}
double VideoCamera::frameRateHz() const {
  return fps_;
}

std::unique_ptr<Device> createVideoCamera(const std::string& role, config::Section& options,
                                          const DriverContext& ctx) {
  VideoCameraConfig c;
  c.source = options.requireString("source");
  c.width = static_cast<int>(options.integer("width", 0, 0, 16384));
  c.height = static_cast<int>(options.integer("height", 0, 0, 16384));
  c.fps = options.number("fps", 0, 0, 10000);
  if (options.has("exposure")) c.exposure = options.requireNumber("exposure", 0, 1e7);
  c.timeout_s = options.number("timeout_s", c.timeout_s, 0.01, 600);
  c.grey = options.boolean("grey", c.grey);
  return std::make_unique<VideoCamera>(role, c, ctx.clock);
}

}  // namespace metabench::drivers
