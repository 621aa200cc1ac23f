// Facial landmarks: the IMM 58-point markup, its .asf reader, iBUG .pts
// reading/writing, and the IMM dataset listing.
//
// IMM: M. B. Stegmann, B. K. Ersbøll, R. Larsen, "FAME – a flexible
// appearance modelling environment", IEEE TMI 22(10), 2003. Each .asf line is
// `<path#> <type> <x rel.> <y rel.> <point#> <connects from> <connects to>`;
// 41 files of the public copy carry 3 extra fields per line (the first 7 mean
// the same), e.g. 14-5f.asf. Coordinates are relative to the image size.
// iBUG .pts: "version: 1 / n_points: N / { x y ... }" in pixels, 1-based
// (Sagonas et al., "300 Faces in-the-Wild Challenge", ICCV-W 2013); the
// reader and writer here convert to and from 0-based pixel coordinates.
#pragma once

#include <array>
#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace facestream {

/// A 2D landmark set as a structure of arrays, in image pixels (0-based,
/// pixel centres at integer coordinates). `x.size() == y.size()` always.
struct Landmarks {
  std::vector<float> x;
  std::vector<float> y;

  std::size_t size() const { return x.size(); }
  bool empty() const { return x.empty(); }
  /// Interleaved (x0, y0, x1, y1, ...), the shape vector of the AAM papers.
  std::vector<float> interleaved() const;
  /// Builds from an interleaved vector of even length.
  static Landmarks from_interleaved(const std::vector<float>& xy);
};

/// The IMM markup: 58 points in 7 paths. "Left"/"right" are the subject's.
namespace imm {
inline constexpr std::size_t kPointCount = 58;
struct Range {
  std::size_t begin;
  std::size_t count;
};
inline constexpr Range kJaw{0, 13};         ///< path 0: chin contour, image left to right
inline constexpr Range kLeftEye{13, 8};     ///< path 1: subject's left eye (image right), closed
inline constexpr Range kRightEye{21, 8};    ///< path 2: subject's right eye (image left), closed
inline constexpr Range kLeftBrow{29, 5};    ///< path 3: subject's left eyebrow
inline constexpr Range kRightBrow{34, 5};   ///< path 4: subject's right eyebrow
inline constexpr Range kMouth{39, 8};       ///< path 5: outer lip contour, closed
inline constexpr Range kNose{47, 11};       ///< path 6: nose bridge, nostrils and base
inline constexpr std::size_t kLeftEyeOuterCorner = 13;   ///< NME normaliser, one end
inline constexpr std::size_t kRightEyeOuterCorner = 21;  ///< NME normaliser, other end
inline constexpr std::size_t kMouthCornerA = 39;
inline constexpr std::size_t kMouthCornerB = 43;
inline constexpr std::array<Range, 7> kPaths{kJaw, kLeftEye, kRightEye, kLeftBrow, kRightBrow, kMouth, kNose};
}  // namespace imm

/// Reads an IMM .asf file. Returns the landmarks in pixels (relative
/// coordinates × `image_width`, `image_height`). Accepts 7 or more fields per
/// point line. Throws Error(kIo) if unreadable, Error(kFormat) naming the file
/// and line if the point count is missing, a line is malformed, or the number
/// of point lines differs from the declared count.
Landmarks read_asf(const std::filesystem::path& file, int image_width = 640, int image_height = 480);

/// Reads an iBUG .pts file. Returns 0-based pixel coordinates. Throws
/// Error(kIo) / Error(kFormat) naming the file and line.
Landmarks read_pts(const std::filesystem::path& file);

/// Writes `points` as an iBUG .pts file (1-based coordinates, as the format
/// defines). Throws Error(kIo) naming the file if it cannot be written.
void write_pts(const std::filesystem::path& file, const Landmarks& points);

/// Reads landmarks by extension (.asf or .pts); another extension is
/// Error(kFormat) listing the supported ones.
Landmarks read_landmarks(const std::filesystem::path& file, int image_width = 640, int image_height = 480);

/// One IMM image: `NN-Kx.jpg` + `NN-Kx.asf`.
struct ImmSample {
  std::filesystem::path image;
  std::filesystem::path annotation;
  int subject = 0;  ///< 1..40
  int type = 0;     ///< 1 frontal neutral, 2 happy, 3/4 rotated ~30°, 5 spot light, 6 arbitrary expression
  char gender = '?';  ///< 'm' or 'f'
  std::string stem() const { return image.stem().string(); }
};

/// Lists the IMM images in `dir` sorted by (subject, type). Throws
/// Error(kData) naming the directory if it holds no IMM image, and
/// Error(kData) naming the file if an image lacks its .asf.
std::vector<ImmSample> list_imm(const std::filesystem::path& dir);

/// The three IMM type-5 annotations whose mouth and nose points are visibly
/// off (06-5m, 36-5m, 40-5m; see the data README): evaluations report
/// spot-light results with and without them.
bool is_known_bad_imm_annotation(std::string_view stem);

/// One iBUG-68 (Multi-PIE order) landmark and the IMM-58 points whose mean
/// stands for it. The two markups sample the face differently (replay/RIG.md
/// explains each group); the eye and mouth corners are the pairs the data
/// README verified on IMM type-1 images.
struct LandmarkCorrespondence {
  int ibug = 0;
  std::vector<int> imm;
  /// false: the IMM point lies on the same contour as the iBUG point but
  /// not at its place along it (the jaw: IMM 0 … 12 spread over iBUG 2 … 14
  /// by index, spaced unlike iBUG's), so it measures the contour, not that
  /// point. A fit to a model's iBUG vertices must leave it out: read as
  /// iBUG 6 … 10 the IMM chin looks like an open jaw.
  bool at_the_ibug_point = true;
};

/// The IMM-58 → iBUG-68 table: 46 of the 68 iBUG points, each with its IMM
/// partners (the inner lips, the outer jaw ends and a few nose and brow
/// points have none).
const std::vector<LandmarkCorrespondence>& imm_to_ibug68();

/// The iBUG point of `k` from IMM points: the mean of `imm_point(i)` over
/// k.imm. `imm_point` maps an IMM index (0 … 57) to any point type with +
/// and / by double (glm vectors, cv::Point2d).
template <class ImmPoint>
auto ibug_from_imm(const LandmarkCorrespondence& k, ImmPoint&& imm_point) {
  auto sum = imm_point(static_cast<std::size_t>(k.imm.front()));
  for (std::size_t j = 1; j < k.imm.size(); ++j) sum = sum + imm_point(static_cast<std::size_t>(k.imm[j]));
  return sum / static_cast<double>(k.imm.size());
}

/// IMM-58 points from iBUG-68 points (e.g. a 68-point AAM's fit, for code
/// that reads the IMM contours: fusion, feature regions). The 46 IMM points
/// with an iBUG partner in imm_to_ibug68() take it (both sides of the nose
/// bridge take the bridge's point); the other 12 are midpoints of their
/// neighbours on the same contour (eyelid middles, nose alae) or the brow
/// end they sit under. `ibug_point(i)` maps an iBUG index (0 … 67) to a
/// point type with + and * by double.
template <class IbugPoint>
auto imm58_from_ibug68(IbugPoint&& ibug_point) {
  using P = decltype(ibug_point(std::size_t{0}));
  std::vector<P> imm(imm::kPointCount, ibug_point(std::size_t{0}));
  const auto at = [&](int i) { return ibug_point(static_cast<std::size_t>(i)); };
  const auto mid = [&](int a, int b) { return (at(a) + at(b)) * 0.5; };
  for (const LandmarkCorrespondence& k : imm_to_ibug68())
    for (int i : k.imm) imm[static_cast<std::size_t>(i)] = at(k.ibug);
  imm[15] = mid(43, 44);  // left eye, upper lid middle
  imm[19] = mid(46, 47);  // left eye, lower lid middle
  imm[23] = mid(37, 38);  // right eye, upper lid middle
  imm[27] = mid(40, 41);  // right eye, lower lid middle
  imm[29] = at(22);       // left brow, inner end (below the upper edge's first point)
  imm[33] = at(26);       // left brow, outer tip
  imm[34] = at(21);       // right brow, inner end
  imm[38] = at(17);       // right brow, outer tip
  imm[49] = mid(29, 31);  // nose alae
  imm[55] = mid(29, 35);
  return imm;
}

}  // namespace facestream
