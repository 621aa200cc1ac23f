// AamModel file I/O: versioned float32/int32 payload with a CRC-32.
#include "facestream/aam/aam_model.h"

#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <string>
#include <type_traits>

#include "facestream/core/error.h"

namespace facestream {

namespace {

constexpr char kMagic[8] = {'F', 'S', 'A', 'A', 'M', 'M', 'D', 'L'};

std::array<std::uint32_t, 256> make_crc_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[i] = c;
  }
  return t;
}

class Writer {
 public:
  template <typename T>
  void scalar(T v) {
    static_assert(sizeof(T) == 4);
    const auto* p = reinterpret_cast<const char*>(&v);
    bytes_.insert(bytes_.end(), p, p + 4);
  }
  template <typename T>
  void array(const std::vector<T>& v) {
    static_assert(sizeof(T) == 4);
    scalar(static_cast<std::uint32_t>(v.size()));
    const auto* p = reinterpret_cast<const char*>(v.data());
    bytes_.insert(bytes_.end(), p, p + 4 * v.size());
  }
  const std::vector<char>& bytes() const { return bytes_; }

 private:
  std::vector<char> bytes_;
};

class Reader {
 public:
  Reader(const std::vector<char>& bytes, const std::filesystem::path& file) : bytes_(bytes), file_(file) {}
  template <typename T>
  T scalar() {
    static_assert(sizeof(T) == 4);
    need(4);
    T v;
    std::memcpy(&v, bytes_.data() + pos_, 4);
    if constexpr (std::is_same_v<T, float>) require_finite(&v, 1);
    pos_ += 4;
    return v;
  }
  template <typename T>
  std::vector<T> array(std::size_t expected = SIZE_MAX) {
    const auto n = scalar<std::uint32_t>();
    if (expected != SIZE_MAX && n != expected)
      fail(ErrorCode::kModel, "'{}': corrupt model: array of {} values where {} were expected", file_.string(), n, expected);
    need(4ull * n);
    std::vector<T> v(n);
    // An empty vector's data() may be null, and memcpy from or to null is
    // undefined even for 0 bytes (found by fuzz_aam_model).
    if (n > 0) std::memcpy(v.data(), bytes_.data() + pos_, 4ull * n);
    if constexpr (std::is_same_v<T, float>) require_finite(v.data(), n);
    pos_ += 4ull * n;
    return v;
  }
  bool done() const { return pos_ == bytes_.size(); }

 private:
  // Every float the trainer writes is finite. A NaN would slip through the
  // range and orthonormality checks (comparisons with NaN are false) and
  // reach the fitter, so the file is rejected here, naming where it is.
  void require_finite(const float* v, std::size_t n) const {
    for (std::size_t i = 0; i < n; ++i)
      if (!std::isfinite(v[i]))
        fail(ErrorCode::kModel,
             "'{}': corrupt model: non-finite value {} at payload byte {} (retrain with `facestream aam train`)",
             file_.string(), v[i], pos_ + 4 * i);
  }
  void need(std::size_t n) const {
    if (pos_ + n > bytes_.size())
      fail(ErrorCode::kModel, "'{}': corrupt model: payload ends inside a field", file_.string());
  }
  const std::vector<char>& bytes_;
  const std::filesystem::path& file_;
  std::size_t pos_ = 0;
};

}  // namespace

std::uint32_t crc32(const void* data, std::size_t size) {
  static const std::array<std::uint32_t, 256> table = make_crc_table();  // constant table, not state
  std::uint32_t c = 0xFFFFFFFFu;
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < size; ++i) c = table[(c ^ p[i]) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

Similarity AamModel::pose_from_box(float x, float y, float width, float height) const {
  Similarity t;
  t.a = box_init.scale_per_box_width * width;
  t.b = 0;
  t.tx = x + 0.5f * width + box_init.dx_per_box_width * width;
  t.ty = y + 0.5f * height + box_init.dy_per_box_width * width;
  return t;
}

void AamModel::save(const std::filesystem::path& file) const {
  Writer w;
  w.scalar(static_cast<std::int32_t>(variant));
  w.scalar(features.dog_sigma_px);
  w.scalar(features.dog_k);
  w.scalar(features.dog_gamma);
  w.scalar(features.canny_low);
  w.scalar(features.canny_high);
  w.scalar(features.canny_blur_sigma_px);
  w.scalar(features.igo_sigma_px);
  w.scalar(features.canny_distance_px);
  w.scalar(features.lcn_gamma);
  w.scalar(features.lcn_sigma_px);
  w.scalar(features.lcn_floor);
  w.scalar(features.lcn_clip);
  w.scalar(static_cast<std::int32_t>(features.canny_map));
  w.scalar(features.canny_falloff_px);
  w.scalar(features.lcn_dog_sigma_px);
  w.scalar(features.lcn_dog_k);
  w.scalar(features.lcn_dog_coarse_sigma_px);
  w.scalar(crop_margin);
  w.scalar(box_init.scale_per_box_width);
  w.scalar(box_init.dx_per_box_width);
  w.scalar(box_init.dy_per_box_width);
  w.scalar(box_init.samples);
  w.array(shape.mean());
  w.array(shape.basis());
  w.array(shape.eigenvalues());
  w.array(shape.triangles());
  w.scalar(static_cast<std::int32_t>(levels.size()));
  for (const AamLevel& l : levels) {
    w.scalar(l.frame_scale);
    w.scalar(l.frame_offset_x);
    w.scalar(l.frame_offset_y);
    w.scalar(static_cast<std::int32_t>(l.frame_width));
    w.scalar(static_cast<std::int32_t>(l.frame_height));
    w.scalar(static_cast<std::int32_t>(l.channels));
    w.array(l.base_shape);
    w.array(l.pixel_index);
    w.array(l.pixel_triangle);
    w.array(l.pixel_barycentric);
    w.array(l.mean_appearance);
    w.array(l.appearance_basis);
    w.array(l.appearance_eigenvalues);
    w.array(l.normalisation_basis);
    w.array(l.update_matrix);
    w.array(l.inverse_hessian);
    w.array(l.prior_matrix);
  }
  const std::vector<char>& payload = w.bytes();
  std::ofstream out(file, std::ios::binary);
  if (!out) fail(ErrorCode::kIo, "cannot write AAM model '{}'", file.string());
  const std::uint32_t version = kAamModelVersion;
  const std::uint64_t size = payload.size();
  const std::uint32_t crc = crc32(payload.data(), payload.size());
  out.write(kMagic, 8);
  out.write(reinterpret_cast<const char*>(&version), 4);
  out.write(reinterpret_cast<const char*>(&size), 8);
  out.write(payload.data(), static_cast<std::streamsize>(payload.size()));
  out.write(reinterpret_cast<const char*>(&crc), 4);
  if (!out) fail(ErrorCode::kIo, "writing AAM model '{}' failed", file.string());
}

AamModel AamModel::load(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(ErrorCode::kIo, "cannot open AAM model '{}'", file.string());
  char magic[8] = {};
  in.read(magic, 8);
  if (!in || std::memcmp(magic, kMagic, 8) != 0)
    fail(ErrorCode::kModel, "'{}' is not a facestream AAM model (bad magic)", file.string());
  std::uint32_t version = 0;
  std::uint64_t size = 0;
  in.read(reinterpret_cast<char*>(&version), 4);
  if (!in) fail(ErrorCode::kModel, "'{}': truncated AAM model (header)", file.string());
  // Version 1 lacks dog_gamma (it follows dog_k from version 2 on); such a
  // model computed eq. 4 on linear grey levels, so it reads as γ = 1.
  if (version < kAamModelOldestVersion || version > kAamModelVersion)
    fail(ErrorCode::kModel,
         "'{}': AAM model version {}, this build reads versions {} to {} (retrain with `facestream aam train`)",
         file.string(), version, kAamModelOldestVersion, kAamModelVersion);
  in.read(reinterpret_cast<char*>(&size), 8);
  if (!in) fail(ErrorCode::kModel, "'{}': truncated AAM model (header)", file.string());
  const auto file_size = std::filesystem::file_size(file);
  // Layout: 8 magic + 4 version + 8 size + payload + 4 CRC.
  if (file_size < 24 || size > file_size - 24)
    fail(ErrorCode::kModel, "'{}': truncated AAM model: header announces {} payload bytes, file has {} bytes", file.string(),
         size, file_size);
  std::vector<char> payload(size);
  in.read(payload.data(), static_cast<std::streamsize>(size));
  std::uint32_t stored_crc = 0;
  in.read(reinterpret_cast<char*>(&stored_crc), 4);
  if (!in) fail(ErrorCode::kModel, "'{}': truncated AAM model", file.string());
  const std::uint32_t crc = crc32(payload.data(), payload.size());
  if (crc != stored_crc)
    fail(ErrorCode::kModel, "'{}': AAM model checksum mismatch (stored {:08x}, computed {:08x}): the file is corrupt",
         file.string(), stored_crc, crc);

  Reader r(payload, file);
  AamModel m;
  const auto variant = r.scalar<std::int32_t>();
  const auto last_variant = version >= 3 ? FeatureVariant::kDogLcn : FeatureVariant::kIgo;
  if (variant < 0 || variant > static_cast<int>(last_variant))
    fail(ErrorCode::kModel, "'{}': corrupt model: feature variant {}", file.string(), variant);
  m.variant = static_cast<FeatureVariant>(variant);
  m.features.dog_sigma_px = r.scalar<float>();
  m.features.dog_k = r.scalar<float>();
  m.features.dog_gamma = version >= 2 ? r.scalar<float>() : 1.0f;
  if (!(m.features.dog_gamma > 0.0f && m.features.dog_gamma <= 1.0f))
    fail(ErrorCode::kModel, "'{}': corrupt model: DoG gamma {}", file.string(), m.features.dog_gamma);
  m.features.canny_low = r.scalar<float>();
  m.features.canny_high = r.scalar<float>();
  m.features.canny_blur_sigma_px = r.scalar<float>();
  m.features.igo_sigma_px = r.scalar<float>();
  if (version >= 3) {
    m.features.canny_distance_px = r.scalar<float>();
    m.features.lcn_gamma = r.scalar<float>();
    m.features.lcn_sigma_px = r.scalar<float>();
    m.features.lcn_floor = r.scalar<float>();
    m.features.lcn_clip = r.scalar<float>();
    if (!(m.features.lcn_gamma > 0.0f && m.features.lcn_gamma <= 1.0f && m.features.lcn_sigma_px > 0.0f &&
          m.features.lcn_clip > 0.0f && m.features.canny_distance_px >= 0.0f))
      fail(ErrorCode::kModel, "'{}': corrupt model: feature settings out of range", file.string());
  }
  // Version 3 chose the Canny map by canny_distance_px alone, and dog_lcn
  // used the dog variant's σ and k; version 4 stores the map, the falloff's
  // λ and dog_lcn's own σ and k.
  m.features.canny_map = m.features.canny_distance_px > 0 ? CannyMap::kDistance : CannyMap::kBlurred;
  m.features.lcn_dog_sigma_px = m.features.dog_sigma_px;
  m.features.lcn_dog_k = m.features.dog_k;
  if (version >= 4) {
    const auto map = r.scalar<std::int32_t>();
    if (map < 0 || map > static_cast<int>(CannyMap::kFalloff))
      fail(ErrorCode::kModel, "'{}': corrupt model: Canny map {}", file.string(), map);
    m.features.canny_map = static_cast<CannyMap>(map);
    m.features.canny_falloff_px = r.scalar<float>();
    if (!(m.features.canny_falloff_px > 0.0f))
      fail(ErrorCode::kModel, "'{}': corrupt model: Canny falloff {} px", file.string(), m.features.canny_falloff_px);
    m.features.lcn_dog_sigma_px = r.scalar<float>();
    m.features.lcn_dog_k = r.scalar<float>();
    if (!(m.features.lcn_dog_sigma_px > 0.0f && m.features.lcn_dog_k > 1.0f))
      fail(ErrorCode::kModel, "'{}': corrupt model: dog_lcn σ {} px, k {}", file.string(), m.features.lcn_dog_sigma_px,
           m.features.lcn_dog_k);
  }
  // Version 5 stores dog_lcn's σ at the coarser levels (earlier: 0, the finest level's σ).
  if (version >= 5) {
    m.features.lcn_dog_coarse_sigma_px = r.scalar<float>();
    if (!(m.features.lcn_dog_coarse_sigma_px >= 0.0f))
      fail(ErrorCode::kModel, "'{}': corrupt model: dog_lcn coarse σ {} px", file.string(), m.features.lcn_dog_coarse_sigma_px);
  }
  m.crop_margin = r.scalar<float>();
  m.box_init.scale_per_box_width = r.scalar<float>();
  m.box_init.dx_per_box_width = r.scalar<float>();
  m.box_init.dy_per_box_width = r.scalar<float>();
  m.box_init.samples = r.scalar<std::int32_t>();
  auto mean = r.array<float>();
  auto basis = r.array<float>();
  auto eigen = r.array<float>();
  auto tris = r.array<std::int32_t>();
  try {
    m.shape = ShapeModel::from_parts(std::move(mean), std::move(basis), std::move(eigen),
                                     std::vector<int>(tris.begin(), tris.end()));
  } catch (const std::invalid_argument& e) {
    fail(ErrorCode::kModel, "'{}': corrupt model: {}", file.string(), e.what());
  }
  const auto level_count = r.scalar<std::int32_t>();
  if (level_count < 1 || level_count > 8)
    fail(ErrorCode::kModel, "'{}': corrupt model: {} levels", file.string(), level_count);
  const std::size_t k = 4 + m.shape.component_count();
  const std::size_t dim = m.shape.mean().size();
  for (int li = 0; li < level_count; ++li) {
    AamLevel l;
    l.frame_scale = r.scalar<float>();
    l.frame_offset_x = r.scalar<float>();
    l.frame_offset_y = r.scalar<float>();
    l.frame_width = r.scalar<std::int32_t>();
    l.frame_height = r.scalar<std::int32_t>();
    l.channels = r.scalar<std::int32_t>();
    if (l.frame_width <= 0 || l.frame_height <= 0 || l.frame_width > 4096 || l.frame_height > 4096 ||
        l.channels != feature_channels(m.variant))
      fail(ErrorCode::kModel, "'{}': corrupt model: level {} frame {}x{}x{}", file.string(), li, l.frame_width,
           l.frame_height, l.channels);
    l.base_shape = r.array<float>(dim);
    l.pixel_index = r.array<std::int32_t>();
    const std::size_t p = l.pixel_index.size();
    const std::size_t pc = p * static_cast<std::size_t>(l.channels);
    l.pixel_triangle = r.array<std::int32_t>(p);
    l.pixel_barycentric = r.array<float>(3 * p);
    l.mean_appearance = r.array<float>(pc);
    l.appearance_basis = r.array<float>();
    l.appearance_eigenvalues = r.array<float>();
    l.normalisation_basis = r.array<float>(2 * pc);
    if (l.appearance_basis.size() != l.appearance_eigenvalues.size() * pc)
      fail(ErrorCode::kModel, "'{}': corrupt model: level {} appearance basis size", file.string(), li);
    l.update_matrix = r.array<float>(k * pc);
    l.inverse_hessian = r.array<float>(k * k);
    l.prior_matrix = r.array<float>(k * k);
    const int frame_pixels = l.frame_width * l.frame_height;
    const int triangle_count = static_cast<int>(m.shape.triangles().size() / 3);
    for (std::size_t i = 0; i < p; ++i)
      if (l.pixel_index[i] < 0 || l.pixel_index[i] >= frame_pixels || l.pixel_triangle[i] < 0 ||
          l.pixel_triangle[i] >= triangle_count)
        fail(ErrorCode::kModel, "'{}': corrupt model: level {} warp table entry {}", file.string(), li, i);
    m.levels.push_back(std::move(l));
  }
  if (!r.done()) fail(ErrorCode::kModel, "'{}': corrupt model: trailing bytes in the payload", file.string());
  return m;
}

}  // namespace facestream
