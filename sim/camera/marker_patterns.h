// The printed marker patterns the simulated camera draws: OpenCV's predefined ArUco and AprilTag
// dictionaries, by name. The one table of dictionary names; analysis/tracking detects with the same
// dictionaries through it.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace metabench::sim {

// The canonical name ("4x4_50") of a dictionary given as "4x4_50", "DICT_4X4_50", "aruco_original",
// "apriltag_36h11" ... (case-insensitive). Throws std::invalid_argument naming the bad name and listing the
// known ones.
std::string canonicalDictionaryName(const std::string& dictionary);
// Whether canonicalDictionaryName() accepts the name. Never throws.
bool knownDictionary(const std::string& dictionary) noexcept;
// The canonical names of every known dictionary, in table order.
std::vector<std::string> knownDictionaries();

// Number of ids in the dictionary (markers 0 .. size - 1). Throws std::invalid_argument on an unknown name.
int dictionarySize(const std::string& dictionary);
// Data cells per side (4 for 4x4, 6 for apriltag_36h11), without the black border. Throws as dictionarySize.
int dictionaryMarkerBits(const std::string& dictionary);

// The cells of marker `id` including its one-cell black border: (bits + 2) x (bits + 2), CV_8UC1, 0 black /
// 255 white, in the marker's own orientation (row 0 at its top edge, first corner top-left). Throws
// std::invalid_argument on an unknown dictionary or an id outside it (naming both). Thread-safe.
cv::Mat markerPattern(const std::string& dictionary, int id);

// The cv::aruco::PREDEFINED_DICTIONARY_NAME value of a dictionary, for code that detects markers with OpenCV
// (kept as int so that this header does not pull in the aruco module). Throws as dictionarySize.
int openCvDictionaryId(const std::string& dictionary);

}  // namespace metabench::sim
