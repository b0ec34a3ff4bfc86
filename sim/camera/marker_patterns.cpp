// Marker patterns from OpenCV 4.6's predefined dictionaries (contrib module `aruco`).
#include "sim/camera/marker_patterns.h"

#include <algorithm>
#include <cctype>
#include <stdexcept>

#include <opencv2/aruco.hpp>

namespace metabench::sim {

namespace {

struct NamedDictionary {
  const char* name;
  cv::aruco::PREDEFINED_DICTIONARY_NAME value;
};

const std::vector<NamedDictionary>& dictionaryTable() {
  using namespace cv::aruco;
  static const std::vector<NamedDictionary> table = {
      {"4x4_50", DICT_4X4_50},
      {"4x4_100", DICT_4X4_100},
      {"4x4_250", DICT_4X4_250},
      {"4x4_1000", DICT_4X4_1000},
      {"5x5_50", DICT_5X5_50},
      {"5x5_100", DICT_5X5_100},
      {"5x5_250", DICT_5X5_250},
      {"5x5_1000", DICT_5X5_1000},
      {"6x6_50", DICT_6X6_50},
      {"6x6_100", DICT_6X6_100},
      {"6x6_250", DICT_6X6_250},
      {"6x6_1000", DICT_6X6_1000},
      {"7x7_50", DICT_7X7_50},
      {"7x7_100", DICT_7X7_100},
      {"7x7_250", DICT_7X7_250},
      {"7x7_1000", DICT_7X7_1000},
      {"aruco_original", DICT_ARUCO_ORIGINAL},
      {"apriltag_16h5", DICT_APRILTAG_16h5},
      {"apriltag_25h9", DICT_APRILTAG_25h9},
      {"apriltag_36h10", DICT_APRILTAG_36h10},
      {"apriltag_36h11", DICT_APRILTAG_36h11},
  };
  return table;
}

// The table entry of a name, or nullptr.
const NamedDictionary* find(const std::string& raw) {
  std::string name = raw;
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  if (name.rfind("dict_", 0) == 0) name = name.substr(5);
  for (const auto& entry : dictionaryTable())
    if (name == entry.name) return &entry;
  return nullptr;
}

const NamedDictionary& lookup(const std::string& raw) {
  if (const NamedDictionary* entry = find(raw)) return *entry;
  std::string known;
  for (const auto& entry : dictionaryTable()) known += (known.empty() ? "" : ", ") + std::string(entry.name);
  throw std::invalid_argument("unknown marker dictionary '" + raw + "' (known: " + known + ")");
}

// OpenCV builds a predefined dictionary on every call (it decodes the byte table): cache them, one per entry.
const cv::aruco::Dictionary& dictionaryOf(const NamedDictionary& entry) {
  static const std::vector<cv::Ptr<cv::aruco::Dictionary>> cache = [] {
    std::vector<cv::Ptr<cv::aruco::Dictionary>> out;
    for (const auto& e : dictionaryTable()) out.push_back(cv::aruco::getPredefinedDictionary(e.value));
    return out;
  }();
  return *cache[static_cast<std::size_t>(&entry - dictionaryTable().data())];
}

}  // namespace

std::string canonicalDictionaryName(const std::string& dictionary) {
  return lookup(dictionary).name;
}

bool knownDictionary(const std::string& dictionary) noexcept {
  try {
    return find(dictionary) != nullptr;
  } catch (...) {  // only std::bad_alloc from the lower-cased copy
    return false;
  }
}

std::vector<std::string> knownDictionaries() {
  std::vector<std::string> names;
  for (const auto& entry : dictionaryTable()) names.emplace_back(entry.name);
  return names;
}

int dictionarySize(const std::string& dictionary) {
  return dictionaryOf(lookup(dictionary)).bytesList.rows;
}

int dictionaryMarkerBits(const std::string& dictionary) {
  return dictionaryOf(lookup(dictionary)).markerSize;
}

cv::Mat markerPattern(const std::string& dictionary, int id) {
  const NamedDictionary& entry = lookup(dictionary);
  const cv::aruco::Dictionary& dict = dictionaryOf(entry);
  const int size = dict.bytesList.rows;
  if (id < 0 || id >= size)
    throw std::invalid_argument("marker id " + std::to_string(id) + " is not in dictionary " + entry.name +
                                " (0.." + std::to_string(size - 1) + ")");
  cv::Mat cells;
  dict.drawMarker(id, dict.markerSize + 2, cells, 1);  // one pixel per cell, the black border included
  return cells;
}

int openCvDictionaryId(const std::string& dictionary) {
  return static_cast<int>(lookup(dictionary).value);
}

}  // namespace metabench::sim
