// CalibrationBoard and BoardPattern: the calibration target's geometry and
// its printed pattern (calibration_board.h). ChArUco layout as OpenCV 4.6's
// cv::aruco::CharucoBoard::create (Garrido-Jurado et al. 2014).
#include "facestream/capture/calibration_board.h"

#include <cmath>
#include <optional>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>

#include "facestream/core/error.h"

namespace facestream {
namespace {

// The predefined dictionaries by the names OpenCV gives them.
constexpr std::pair<std::string_view, cv::aruco::PREDEFINED_DICTIONARY_NAME> kDictionaries[] = {
    {"DICT_4X4_50", cv::aruco::DICT_4X4_50},         {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
    {"DICT_4X4_250", cv::aruco::DICT_4X4_250},       {"DICT_4X4_1000", cv::aruco::DICT_4X4_1000},
    {"DICT_5X5_50", cv::aruco::DICT_5X5_50},         {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
    {"DICT_5X5_250", cv::aruco::DICT_5X5_250},       {"DICT_5X5_1000", cv::aruco::DICT_5X5_1000},
    {"DICT_6X6_50", cv::aruco::DICT_6X6_50},         {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
    {"DICT_6X6_250", cv::aruco::DICT_6X6_250},       {"DICT_6X6_1000", cv::aruco::DICT_6X6_1000},
    {"DICT_7X7_50", cv::aruco::DICT_7X7_50},         {"DICT_7X7_100", cv::aruco::DICT_7X7_100},
    {"DICT_7X7_250", cv::aruco::DICT_7X7_250},       {"DICT_7X7_1000", cv::aruco::DICT_7X7_1000},
    {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL},
};

std::optional<cv::aruco::PREDEFINED_DICTIONARY_NAME> find_dictionary(std::string_view name) {
  for (const auto& [n, d] : kDictionaries)
    if (n == name) return d;
  return std::nullopt;
}

std::string dictionary_names() {
  std::string s;
  for (const auto& [n, d] : kDictionaries) s += (s.empty() ? "" : ", ") + std::string(n);
  return s;
}

// Markers a ChArUco board carries: one per white square.
int charuco_marker_count(int squares_x, int squares_y) { return squares_x * squares_y / 2; }

}  // namespace

CalibrationBoard CalibrationBoard::from_config(const ConfigNode& node) {
  CalibrationBoard b;
  node.read_enum("type", b.type, {{"chessboard", Type::kChessboard}, {"charuco", Type::kCharuco}});
  node.read("squares_x", b.squares_x);
  node.read("squares_y", b.squares_y);
  node.read("square_size_m", b.square_size_m);
  for (const auto& [key, value] : {std::pair{"squares_x", b.squares_x}, std::pair{"squares_y", b.squares_y}})
    if (value < 3 || value > 64) node.fail(key, fmt::format("must be in [3, 64], got {}", value));
  if (!(b.square_size_m > 0 && b.square_size_m <= 1))
    node.fail("square_size_m", fmt::format("must be in (0, 1] metres, got {}", b.square_size_m));
  // The marker keys describe only ChArUco boards; on a chessboard they would
  // be settings that do nothing.
  if (b.type == Type::kCharuco) {
    node.read("marker_size_m", b.marker_size_m);
    node.read("dictionary", b.dictionary);
    if (!(b.marker_size_m > 0 && b.marker_size_m < b.square_size_m))
      node.fail("marker_size_m", fmt::format("must be in (0, square_size_m = {}) metres, got {}", b.square_size_m,
                                             b.marker_size_m));
    const auto dict = find_dictionary(b.dictionary);
    if (!dict) node.fail("dictionary", fmt::format("unknown dictionary '{}' (accepted: {})", b.dictionary, dictionary_names()));
    const int have = cv::aruco::getPredefinedDictionary(*dict)->bytesList.rows;
    const int need = charuco_marker_count(b.squares_x, b.squares_y);
    if (need > have)
      node.fail("dictionary", fmt::format("{} holds {} markers, a {}x{} ChArUco board needs {}", b.dictionary, have,
                                          b.squares_x, b.squares_y, need));
  } else {
    // findChessboardCorners' corner order of a square grid is ambiguous under
    // 90° turns, which no labelling rule can undo for every camera alike.
    if (b.squares_x == b.squares_y)
      node.fail("squares_y", fmt::format("a chessboard needs squares_x != squares_y, got {} and {}", b.squares_x, b.squares_y));
    for (const char* key : {"marker_size_m", "dictionary"})
      if (node.has(key)) node.fail(key, "only a charuco board has markers (board.type is chessboard)");
  }
  return b;
}

std::size_t CalibrationBoard::corner_count() const noexcept {
  return static_cast<std::size_t>(squares_x - 1) * static_cast<std::size_t>(squares_y - 1);
}

std::vector<cv::Point3f> CalibrationBoard::corner_points() const {
  std::vector<cv::Point3f> points;
  points.reserve(corner_count());
  for (int j = 0; j < squares_y - 1; ++j)
    for (int i = 0; i < squares_x - 1; ++i)
      points.emplace_back(static_cast<float>((i + 1) * square_size_m), static_cast<float>((j + 1) * square_size_m), 0.0f);
  return points;
}

cv::Point2d CalibrationBoard::grid_size_m() const noexcept {
  return {squares_x * square_size_m, squares_y * square_size_m};
}

std::string CalibrationBoard::describe() const {
  if (type == Type::kChessboard)
    return fmt::format("chessboard {}x{} squares of {:g} mm", squares_x, squares_y, square_size_m * 1e3);
  return fmt::format("charuco {}x{} squares of {:g} mm, markers {:g} mm {}", squares_x, squares_y, square_size_m * 1e3,
                     marker_size_m * 1e3, dictionary);
}

cv::Ptr<cv::aruco::CharucoBoard> CalibrationBoard::make_charuco() const {
  if (type != Type::kCharuco) precondition_failed("CalibrationBoard::make_charuco: the board is a chessboard");
  const auto dict = find_dictionary(dictionary);
  if (!dict) fail(ErrorCode::kConfig, "unknown ArUco dictionary '{}' (accepted: {})", dictionary, dictionary_names());
  return cv::aruco::CharucoBoard::create(squares_x, squares_y, static_cast<float>(square_size_m),
                                         static_cast<float>(marker_size_m), cv::aruco::getPredefinedDictionary(*dict));
}

BoardPattern::BoardPattern(const CalibrationBoard& board, double margin_m) : board_(board), margin_m_(margin_m) {
  if (!(margin_m >= 0)) precondition_failed("BoardPattern: margin_m must be >= 0, got {}", margin_m);
  square_marker_.assign(static_cast<std::size_t>(board.squares_x * board.squares_y), -1);
  if (board.type != CalibrationBoard::Type::kCharuco) return;
  const cv::Ptr<cv::aruco::CharucoBoard> charuco = board.make_charuco();
  const int bits = charuco->dictionary->markerSize;
  for (std::size_t k = 0; k < charuco->objPoints.size(); ++k) {
    const std::vector<cv::Point3f>& c = charuco->objPoints[k];  // marker image corners: TL, TR, BR, BL
    Marker m;
    m.origin = {c[0].x, c[0].y};
    m.axis_u = {c[1].x - c[0].x, c[1].y - c[0].y};
    m.axis_v = {c[3].x - c[0].x, c[3].y - c[0].y};
    // One pixel per cell, border included: the image is the bit grid.
    cv::Mat image;
    charuco->dictionary->drawMarker(charuco->ids[k], bits + 2, image, 1);
    m.bits = image;
    const cv::Point2d centre = m.origin + 0.5 * (m.axis_u + m.axis_v);
    const int i = static_cast<int>(std::floor(centre.x / board.square_size_m));
    const int j = static_cast<int>(std::floor(centre.y / board.square_size_m));
    square_marker_[static_cast<std::size_t>(j * board.squares_x + i)] = static_cast<int>(markers_.size());
    markers_.push_back(std::move(m));
  }
  // The marker image is read top-left → top-right → bottom-left; seen from
  // the side it reads correctly on, u × v points away from the viewer (image
  // x right, y down, z into the image). OpenCV 4.6 lays the board out with
  // y up, so u × v is −z and the printed side faces +z.
  const Marker& m0 = markers_.front();
  const double cross = m0.axis_u.x * m0.axis_v.y - m0.axis_u.y * m0.axis_v.x;
  front_normal_z_ = cross < 0 ? 1.0 : -1.0;
}

float BoardPattern::reflectance(double x, double y) const noexcept {
  const double s = board_.square_size_m;
  const cv::Point2d grid = board_.grid_size_m();
  if (x < -margin_m_ || y < -margin_m_ || x > grid.x + margin_m_ || y > grid.y + margin_m_) return -1.0f;
  if (x < 0 || y < 0 || x >= grid.x || y >= grid.y) return 1.0f;
  const int i = std::min(static_cast<int>(x / s), board_.squares_x - 1);
  const int j = std::min(static_cast<int>(y / s), board_.squares_y - 1);
  if (board_.type == CalibrationBoard::Type::kChessboard) return (i + j) % 2 == 0 ? 0.0f : 1.0f;
  const int k = square_marker_[static_cast<std::size_t>(j * board_.squares_x + i)];
  if (k < 0) return 0.0f;  // ChArUco: the squares without a marker are the black ones
  const Marker& m = markers_[static_cast<std::size_t>(k)];
  const cv::Point2d d(x - m.origin.x, y - m.origin.y);
  const double u = d.dot(m.axis_u) / m.axis_u.dot(m.axis_u);
  const double v = d.dot(m.axis_v) / m.axis_v.dot(m.axis_v);
  if (u < 0 || v < 0 || u >= 1 || v >= 1) return 1.0f;  // the white square around the marker
  const int cells = m.bits.cols;
  const int col = std::min(static_cast<int>(u * cells), cells - 1);
  const int row = std::min(static_cast<int>(v * cells), cells - 1);
  return m.bits(row, col) ? 1.0f : 0.0f;
}

}  // namespace facestream
