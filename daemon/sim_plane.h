// The simulated bench's plane calibration: a ChArUco board laid on the specimen plane of a sim camera,
// photographed by that camera and fitted as `metabench track-calibrate --plane` fits a lab's photo.
#pragma once

#include <opencv2/core.hpp>

#include "analysis/tracking/calibration.h"
#include "drivers/camera/sim_camera.h"
#include "sim/world.h"

namespace metabench::daemon {

// The sim camera's pinhole as a full calibration would find it: focal length, principal point at the image
// centre, no distortion.
analysis::tracking::CameraCalibration simCameraIntrinsics(const drivers::SimCamera& camera);

// Renders `board` lying on the plane, centred at `centre_mm` (plane mm), with a camera like `camera` (its
// placement, tilt, illumination and noise; none of its markers), detects its corners and fits the plane
// homography (planeFromCharuco), shifted from board to plane millimetres. Returns the intrinsics with the
// plane. Throws std::runtime_error when the board is not seen well enough (fewer than 6 corners: move it
// into the view or make it larger).
analysis::tracking::CameraCalibration simBoardCalibration(const drivers::SimCamera& camera, sim::World& world,
                                                          const analysis::tracking::CharucoBoardSpec& board,
                                                          cv::Point2d centre_mm);

}  // namespace metabench::daemon
