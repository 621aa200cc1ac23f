// IMM .asf and iBUG .pts landmark files (see landmarks.h for the formats).
#include "facestream/aam/landmarks.h"

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "facestream/core/error.h"

namespace facestream {

std::vector<float> Landmarks::interleaved() const {
  std::vector<float> xy(2 * size());
  for (std::size_t i = 0; i < size(); ++i) {
    xy[2 * i] = x[i];
    xy[2 * i + 1] = y[i];
  }
  return xy;
}

Landmarks Landmarks::from_interleaved(const std::vector<float>& xy) {
  if (xy.size() % 2 != 0) precondition_failed("Landmarks::from_interleaved: odd length {}", xy.size());
  Landmarks l;
  l.x.resize(xy.size() / 2);
  l.y.resize(xy.size() / 2);
  for (std::size_t i = 0; i < l.size(); ++i) {
    l.x[i] = xy[2 * i];
    l.y[i] = xy[2 * i + 1];
  }
  return l;
}

namespace {

std::string_view trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::ifstream open_text(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) fail(ErrorCode::kIo, "cannot open landmark file '{}'", file.string());
  return in;
}

}  // namespace

Landmarks read_asf(const std::filesystem::path& file, int image_width, int image_height) {
  if (image_width <= 0 || image_height <= 0)
    precondition_failed("read_asf: image size must be positive, got {}x{}", image_width, image_height);
  std::ifstream in = open_text(file);
  std::string line;
  int line_no = 0;
  long declared = -1;
  Landmarks out;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string_view t = trim(line);
    if (t.empty() || t.front() == '#') continue;
    if (declared < 0) {
      // The first non-comment line is the point count.
      const auto r = std::from_chars(t.data(), t.data() + t.size(), declared);
      if (r.ec != std::errc() || r.ptr != t.data() + t.size() || declared <= 0)
        fail(ErrorCode::kFormat, "{}:{}: expected the number of model points, got '{}'", file.string(), line_no, t);
      continue;
    }
    if (static_cast<long>(out.size()) == declared) break;  // the host image name follows the points
    std::istringstream fields{std::string(t)};
    double path = 0, type = 0, rx = 0, ry = 0, index = 0, from = 0, to = 0;
    if (!(fields >> path >> type >> rx >> ry >> index >> from >> to))
      fail(ErrorCode::kFormat, "{}:{}: expected at least 7 fields '<path> <type> <x> <y> <point> <from> <to>', got '{}'",
           file.string(), line_no, t);
    if (static_cast<long>(index) != static_cast<long>(out.size()))
      fail(ErrorCode::kFormat, "{}:{}: point number {} out of order (expected {})", file.string(), line_no, index,
           out.size());
    // Relative coordinates span the image: pixel = rel × size (IMM convention).
    out.x.push_back(static_cast<float>(rx * image_width));
    out.y.push_back(static_cast<float>(ry * image_height));
  }
  if (declared < 0) fail(ErrorCode::kFormat, "'{}': no point count found (not an .asf file?)", file.string());
  if (static_cast<long>(out.size()) != declared)
    fail(ErrorCode::kFormat, "'{}': declares {} points but holds {}", file.string(), declared, out.size());
  return out;
}

Landmarks read_pts(const std::filesystem::path& file) {
  std::ifstream in = open_text(file);
  std::string line;
  int line_no = 0;
  long declared = -1;
  bool in_block = false;
  bool closed = false;
  Landmarks out;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string_view t = trim(line);
    if (t.empty()) continue;
    if (!in_block) {
      if (t.rfind("version", 0) == 0) continue;
      if (t.rfind("n_points", 0) == 0) {
        const auto colon = t.find(':');
        const std::string_view v = colon == std::string_view::npos ? std::string_view{} : trim(t.substr(colon + 1));
        const auto r = std::from_chars(v.data(), v.data() + v.size(), declared);
        if (r.ec != std::errc() || declared <= 0)
          fail(ErrorCode::kFormat, "{}:{}: bad n_points '{}'", file.string(), line_no, t);
        continue;
      }
      if (t == "{") {
        in_block = true;
        continue;
      }
      fail(ErrorCode::kFormat, "{}:{}: unexpected '{}' before the point block", file.string(), line_no, t);
    }
    if (t == "}") {
      closed = true;
      break;
    }
    std::istringstream fields{std::string(t)};
    double px = 0, py = 0;
    if (!(fields >> px >> py)) fail(ErrorCode::kFormat, "{}:{}: expected 'x y', got '{}'", file.string(), line_no, t);
    out.x.push_back(static_cast<float>(px - 1.0));  // .pts is 1-based (Matlab convention)
    out.y.push_back(static_cast<float>(py - 1.0));
  }
  if (declared < 0) fail(ErrorCode::kFormat, "'{}': no n_points header", file.string());
  if (!closed) fail(ErrorCode::kFormat, "'{}': point block not closed with '}}'", file.string());
  if (static_cast<long>(out.size()) != declared)
    fail(ErrorCode::kFormat, "'{}': n_points is {} but the block holds {}", file.string(), declared, out.size());
  return out;
}

void write_pts(const std::filesystem::path& file, const Landmarks& points) {
  if (points.x.size() != points.y.size()) precondition_failed("write_pts: x and y differ in length");
  std::ofstream out(file);
  if (!out) fail(ErrorCode::kIo, "cannot write landmark file '{}'", file.string());
  out << "version: 1\nn_points: " << points.size() << "\n{\n";
  for (std::size_t i = 0; i < points.size(); ++i)
    out << fmt::format("{:.3f} {:.3f}\n", points.x[i] + 1.0f, points.y[i] + 1.0f);
  out << "}\n";
  if (!out) fail(ErrorCode::kIo, "writing '{}' failed", file.string());
}

Landmarks read_landmarks(const std::filesystem::path& file, int image_width, int image_height) {
  // Dispatch by extension, so another format is one line here.
  const std::string ext = file.extension().string();
  if (ext == ".asf") return read_asf(file, image_width, image_height);
  if (ext == ".pts") return read_pts(file);
  fail(ErrorCode::kFormat, "'{}': unsupported landmark format '{}' (supported: .asf, .pts)", file.string(), ext);
}

std::vector<ImmSample> list_imm(const std::filesystem::path& dir) {
  std::vector<ImmSample> samples;
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) fail(ErrorCode::kData, "IMM directory '{}' not found", dir.string());
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    const auto& p = entry.path();
    if (p.extension() != ".jpg") continue;
    const std::string stem = p.stem().string();
    int subject = 0, type = 0;
    char gender = 0;
    // NN-Kx: two-digit subject, image type, gender letter.
    if (std::sscanf(stem.c_str(), "%2d-%1d%c", &subject, &type, &gender) != 3 || stem.size() != 5) continue;
    ImmSample s;
    s.image = p;
    s.annotation = p;
    s.annotation.replace_extension(".asf");
    s.subject = subject;
    s.type = type;
    s.gender = gender;
    if (!std::filesystem::exists(s.annotation))
      fail(ErrorCode::kData, "IMM image '{}' has no annotation '{}'", p.string(), s.annotation.string());
    samples.push_back(std::move(s));
  }
  if (samples.empty()) fail(ErrorCode::kData, "'{}' holds no IMM image (NN-Kx.jpg)", dir.string());
  std::sort(samples.begin(), samples.end(), [](const ImmSample& a, const ImmSample& b) {
    return a.subject != b.subject ? a.subject < b.subject : a.type < b.type;
  });
  return samples;
}

bool is_known_bad_imm_annotation(std::string_view stem) {
  return stem == "06-5m" || stem == "36-5m" || stem == "40-5m";
}

const std::vector<LandmarkCorrespondence>& imm_to_ibug68() {
  // iBUG index ← IMM indices (mean). Eye and mouth corners are the pairs the
  // data README verified on IMM type-1 images; the rest were read off the
  // IMM contours (replay/RIG.md explains each group).
  static const std::vector<LandmarkCorrespondence> table = [] {
    std::vector<LandmarkCorrespondence> t;
    for (int i = 0; i <= 12; ++i) t.push_back({2 + i, {i}, false});  // jaw: IMM 0..12 span iBUG 2..14, spaced unlike it
    const std::vector<std::pair<int, std::vector<int>>> rest = {
        // eye on the image's left (subject's right): corners 21, 25; lids 22/24 upper, 26/28 lower
        {36, {21}}, {37, {22}}, {38, {24}}, {39, {25}}, {40, {26}}, {41, {28}},
        // eye on the image's right: corners 17 (inner), 13 (outer)
        {42, {17}}, {43, {16}}, {44, {14}}, {45, {13}}, {46, {20}}, {47, {18}},
        // brows: upper edge, outer tip to inner end
        {17, {37}}, {19, {36}}, {21, {35}}, {22, {30}}, {24, {31}}, {26, {32}},
        // nose: bridge top and middle from the two sides of the IMM bridge; lower nose ala to ala
        {27, {47, 57}}, {28, {48, 56}}, {31, {50}}, {32, {51}}, {33, {52}}, {34, {53}}, {35, {54}},
        // mouth (outer lip contour): corners 39, 43; upper 40-42; lower 44-46
        {48, {39}}, {50, {40}}, {51, {41}}, {52, {42}}, {54, {43}}, {56, {44}}, {57, {45}}, {58, {46}},
    };
    for (const auto& [ibug, imm] : rest) t.push_back({ibug, imm});
    return t;
  }();
  return table;
}

}  // namespace facestream
