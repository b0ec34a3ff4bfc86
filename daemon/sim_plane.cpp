// The simulated bench's plane calibration from a rendered ChArUco board.
#include "daemon/sim_plane.h"

#include <stdexcept>

namespace metabench::daemon {

analysis::tracking::CameraCalibration simCameraIntrinsics(const drivers::SimCamera& camera) {
  analysis::tracking::CameraCalibration cal;
  cal.image_size = camera.resolution();
  const double f = camera.config().focal_px;
  // The sim camera's principal point, in OpenCV's pixel convention (SimCamera::project).
  cal.camera_matrix =
      cv::Matx33d(f, 0, (cal.image_size.width - 1) / 2.0, 0, f, (cal.image_size.height - 1) / 2.0, 0, 0, 1);
  cal.distortion = {0, 0, 0, 0, 0};
  return cal;
}

analysis::tracking::CameraCalibration simBoardCalibration(const drivers::SimCamera& camera, sim::World& world,
                                                          const analysis::tracking::CharucoBoardSpec& board,
                                                          cv::Point2d centre_mm) {
  drivers::SimCameraConfig cfg = camera.config();
  cfg.markers.clear();
  drivers::SimCamera photographer("board", cfg, world);
  const double w = board.squares_x * board.square_mm, h = board.squares_y * board.square_mm;
  const double x0 = centre_mm.x - w / 2, y0 = centre_mm.y - h / 2;
  // The board picture's top-left corner on (x0, y0), its rows along +y: board mm = plane mm - (x0, y0).
  photographer.addFixedPattern(
      analysis::tracking::drawCharucoBoard(board, 40),
      {cv::Point2d(x0, y0), cv::Point2d(x0 + w, y0), cv::Point2d(x0 + w, y0 + h), cv::Point2d(x0, y0 + h)});
  photographer.open();
  auto frame = photographer.grab();
  if (!frame) throw std::runtime_error("sim camera: " + frame.error().describe());
  analysis::tracking::CameraCalibration cal = simCameraIntrinsics(camera);
  const cv::Matx33d board_mm = analysis::tracking::planeFromCharuco(frame.value().image, board, cal);
  cal.plane_px_to_mm = cv::Matx33d(1, 0, x0, 0, 1, y0, 0, 0, 1) * board_mm;
  return cal;
}

}  // namespace metabench::daemon
