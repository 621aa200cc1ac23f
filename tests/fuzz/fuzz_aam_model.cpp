// Fuzz target: the AAM model loader (AamModel::load; "FSAAMMDL", u32
// version, u64 payload size, payload, CRC-32 of the payload). The input is
// loaded as it is (the header checks and the checksum), and then once more
// with magic, version, size and CRC repaired around the mutated payload, so
// that the payload parser behind the checksum is fuzzed too. Any input must
// give a model that satisfies the size invariants of aam_model.h or a
// facestream::Error, never a crash, UB, a hang or another exception type.
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>
#include <vector>

#include "facestream/aam/aam_model.h"
#include "facestream/core/error.h"

namespace {

namespace fs = std::filesystem;

constexpr std::size_t kHeaderBytes = 8 + 4 + 8;  // magic, version, payload size
constexpr std::size_t kCrcBytes = 4;

// The per-process model file every run rewrites, removed at exit.
struct ModelFile {
  fs::path path =
      fs::temp_directory_path() / ("facestream_fuzz_aam_model." + std::to_string(::getpid()) + ".fsaam");
  ~ModelFile() {
    std::error_code ec;
    fs::remove(path, ec);
  }
};

const fs::path& model_file() {
  static const ModelFile file;
  return file.path;
}

// The sizes aam_model.h documents; load() must never return a model that breaks them.
void check(const facestream::AamModel& m) {
  const std::size_t dim = m.shape.mean().size();
  const std::size_t k = 4 + m.shape.component_count();
  const std::size_t triangles = m.shape.triangles().size() / 3;
  if (m.levels.empty()) __builtin_trap();
  for (const facestream::AamLevel& l : m.levels) {
    const std::size_t p = l.pixel_count();
    const std::size_t pc = p * static_cast<std::size_t>(l.channels);
    if (l.base_shape.size() != dim || l.pixel_triangle.size() != p || l.pixel_barycentric.size() != 3 * p ||
        l.mean_appearance.size() != pc || l.appearance_basis.size() != l.appearance_components() * pc ||
        l.normalisation_basis.size() != 2 * pc || l.update_matrix.size() != k * pc ||
        l.inverse_hessian.size() != k * k || l.prior_matrix.size() != k * k)
      __builtin_trap();
    const auto frame_pixels = static_cast<long long>(l.frame_width) * l.frame_height;
    for (std::size_t i = 0; i < p; ++i)
      if (l.pixel_index[i] < 0 || l.pixel_index[i] >= frame_pixels || l.pixel_triangle[i] < 0 ||
          static_cast<std::size_t>(l.pixel_triangle[i]) >= triangles)
        __builtin_trap();
  }
  (void)m.pose_from_box(10, 20, 100, 120);
}

void load(const std::uint8_t* data, std::size_t size) {
  {
    std::ofstream out(model_file(), std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    check(facestream::AamModel::load(model_file()));
  } catch (const facestream::Error&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  load(data, size);
  if (size < kHeaderBytes + kCrcBytes) return 0;
  // The same payload with a valid frame: everything between the header and
  // the last 4 bytes is the payload.
  std::vector<std::uint8_t> fixed(data, data + size);
  const std::uint32_t version = facestream::kAamModelVersion;
  const std::uint64_t payload_size = size - kHeaderBytes - kCrcBytes;
  std::memcpy(fixed.data(), "FSAAMMDL", 8);
  std::memcpy(fixed.data() + 8, &version, 4);
  std::memcpy(fixed.data() + 12, &payload_size, 8);
  const std::uint32_t crc = facestream::crc32(fixed.data() + kHeaderBytes, payload_size);
  std::memcpy(fixed.data() + size - kCrcBytes, &crc, 4);
  if (std::memcmp(fixed.data(), data, size) != 0) load(fixed.data(), fixed.size());
  return 0;
}
