// AamModel file: round trip, and each corrupt-file case rejected with its message.
#include "facestream/aam/aam_model.h"

#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>

#include <gtest/gtest.h>

#include "imm_subset.h"
#include "test_support.h"

namespace facestream {
namespace {

std::vector<char> read_all(const std::filesystem::path& f) {
  std::ifstream in(f, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

void write_all(const std::filesystem::path& f, const std::vector<char>& bytes) {
  std::ofstream out(f, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

class AamModelFile : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
    // 3 subjects, one small level: enough structure for a real model file.
    const auto images = test::load_imm(imm, 1, 3, {1, 2, 3, 4, 6});
    AamTrainingConfig c;
    c.variant = FeatureVariant::kIgo;
    c.levels = 2;
    c.mean_shape_width_px = 40;
    model_ = train_aam(test::as_training(images), c);
    dir_ = test::temp_dir("aam_model");
    file_ = dir_ / "m.fsaam";
    model_.save(file_);
  }
  AamModel model_;
  std::filesystem::path dir_, file_;
};

TEST_F(AamModelFile, RoundTripIsExact) {
  const AamModel r = AamModel::load(file_);
  EXPECT_EQ(r.variant, model_.variant);
  EXPECT_EQ(r.shape.mean(), model_.shape.mean());
  EXPECT_EQ(r.shape.basis(), model_.shape.basis());
  EXPECT_EQ(r.shape.triangles(), model_.shape.triangles());
  ASSERT_EQ(r.levels.size(), 2u);
  for (std::size_t l = 0; l < 2; ++l) {
    EXPECT_EQ(r.levels[l].pixel_index, model_.levels[l].pixel_index);
    EXPECT_EQ(r.levels[l].pixel_barycentric, model_.levels[l].pixel_barycentric);
    EXPECT_EQ(r.levels[l].update_matrix, model_.levels[l].update_matrix);
    EXPECT_EQ(r.levels[l].appearance_basis, model_.levels[l].appearance_basis);
  }
  EXPECT_EQ(r.box_init.samples, model_.box_init.samples);
  EXPECT_EQ(r.features.dog_sigma_px, model_.features.dog_sigma_px);
  EXPECT_EQ(r.features.dog_gamma, model_.features.dog_gamma);
  EXPECT_EQ(r.features.lcn_sigma_px, model_.features.lcn_sigma_px);
  EXPECT_EQ(r.features.lcn_clip, model_.features.lcn_clip);
  EXPECT_EQ(r.features.canny_distance_px, model_.features.canny_distance_px);
  EXPECT_EQ(r.features.canny_map, model_.features.canny_map);
  EXPECT_EQ(r.features.canny_falloff_px, model_.features.canny_falloff_px);
  EXPECT_EQ(r.features.lcn_dog_sigma_px, model_.features.lcn_dog_sigma_px);
  EXPECT_EQ(r.features.lcn_dog_k, model_.features.lcn_dog_k);
  EXPECT_EQ(r.features.lcn_dog_coarse_sigma_px, model_.features.lcn_dog_coarse_sigma_px);
}

// Byte offsets of the feature settings in a version-5 file: after the
// 20-byte header, the variant and seven feature floats, then version 3's
// five (canny_distance_px, lcn_*), then version 4's four (canny_map,
// canny_falloff_px, lcn_dog_sigma_px, lcn_dog_k), then version 5's one
// (lcn_dog_coarse_sigma_px).
constexpr std::size_t kHeader = 8 + 4 + 8, kGammaAt = kHeader + 3 * 4, kVersion3At = kHeader + 8 * 4,
                      kVersion4At = kVersion3At + 5 * 4, kVersion5At = kVersion4At + 4 * 4;

// `bytes` as a file of `version`: its header and CRC rewritten to match.
void restamp(std::vector<char>& bytes, std::uint32_t version) {
  const std::uint64_t size = bytes.size() - kHeader - 4;
  const std::uint32_t crc = crc32(bytes.data() + kHeader, size);
  std::memcpy(bytes.data() + 8, &version, 4);
  std::memcpy(bytes.data() + 12, &size, 8);
  std::memcpy(bytes.data() + kHeader + size, &crc, 4);
}

// A version-4 file stores the Canny map and its falloff: a falloff model
// reads back as one, with its λ.
TEST_F(AamModelFile, CannyMapRoundTrips) {
  AamModel falloff = model_;
  falloff.features.canny_map = CannyMap::kFalloff;
  falloff.features.canny_falloff_px = 5.5f;
  falloff.save(dir_ / "falloff.fsaam");
  const AamModel r = AamModel::load(dir_ / "falloff.fsaam");
  EXPECT_EQ(r.features.canny_map, CannyMap::kFalloff);
  EXPECT_EQ(r.features.canny_falloff_px, 5.5f);
  auto bytes = read_all(dir_ / "falloff.fsaam");
  const std::int32_t bad_map = 7;
  std::memcpy(bytes.data() + kVersion4At, &bad_map, 4);
  restamp(bytes, kAamModelVersion);
  write_all(dir_ / "bad_map.fsaam", bytes);
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "bad_map.fsaam"), ErrorCode::kModel, "corrupt model: Canny map 7");
}

// A version-5 file stores dog_lcn's coarse-level σ; a version-4 file lacks
// it and reads as one σ at every level (0), as such a model was trained.
TEST_F(AamModelFile, CoarseSigmaRoundTripsAndVersionFourReadsWithoutIt) {
  AamModel m = model_;
  m.features.lcn_dog_sigma_px = 0.6f;
  m.features.lcn_dog_coarse_sigma_px = 1.0f;
  m.save(dir_ / "v5.fsaam");
  EXPECT_EQ(AamModel::load(dir_ / "v5.fsaam").features.lcn_dog_coarse_sigma_px, 1.0f);
  auto bytes = read_all(dir_ / "v5.fsaam");
  bytes.erase(bytes.begin() + kVersion5At, bytes.begin() + kVersion5At + 4);
  restamp(bytes, 4);
  write_all(dir_ / "v4.fsaam", bytes);
  const AamModel r = AamModel::load(dir_ / "v4.fsaam");
  EXPECT_EQ(r.features.lcn_dog_coarse_sigma_px, 0.0f);
  EXPECT_EQ(r.features.lcn_dog_sigma_px, 0.6f);
  EXPECT_EQ(r.crop_margin, model_.crop_margin);
  EXPECT_EQ(r.levels.size(), model_.levels.size());
}

// A version-3 file lacks version 4's four settings (and version 5's one). Its Canny map follows
// from canny_distance_px as it did then (the distance map when > 0, else
// the blurred binary map), and its dog_lcn used the dog variant's σ and k.
TEST_F(AamModelFile, VersionThreeFileReadsItsCannyMapFromTheDistance) {
  for (const float distance : {0.0f, 4.0f}) {
    AamModel m = model_;
    m.features.canny_distance_px = distance;
    m.features.canny_map = CannyMap::kMagnitude;  // not stored in version 3
    m.features.lcn_dog_sigma_px = 0.7f;             // nor this
    m.save(dir_ / "v4.fsaam");
    auto bytes = read_all(dir_ / "v4.fsaam");
    bytes.erase(bytes.begin() + kVersion4At, bytes.begin() + kVersion4At + 5 * 4);
    restamp(bytes, 3);
    write_all(dir_ / "v3.fsaam", bytes);
    const AamModel r = AamModel::load(dir_ / "v3.fsaam");
    EXPECT_EQ(r.features.canny_map, distance > 0 ? CannyMap::kDistance : CannyMap::kBlurred) << distance;
    EXPECT_EQ(r.features.canny_distance_px, distance);
    EXPECT_EQ(r.features.canny_falloff_px, FeatureConfig{}.canny_falloff_px);
    EXPECT_EQ(r.features.lcn_dog_sigma_px, model_.features.dog_sigma_px);
    EXPECT_EQ(r.features.lcn_dog_k, model_.features.dog_k);
    EXPECT_EQ(r.features.lcn_clip, model_.features.lcn_clip);
    EXPECT_EQ(r.levels.size(), model_.levels.size());
  }
}

// A version-1 file is the version-5 layout without the version-3 to -5
// feature settings (canny_distance_px, the lcn_* values, canny_map,
// canny_falloff_px, lcn_dog_*: the 40 bytes after variant and the seven older feature
// floats) and without dog_gamma (the 4 bytes after variant, dog_sigma_px and
// dog_k); it reads as eq. 4 on linear grey levels, γ = 1, the newer
// settings at their defaults, and everything else as stored.
TEST_F(AamModelFile, VersionOneFileReadsWithLinearDog) {
  auto bytes = read_all(file_);
  bytes.erase(bytes.begin() + kVersion3At, bytes.begin() + kVersion3At + 10 * 4);
  bytes.erase(bytes.begin() + kGammaAt, bytes.begin() + kGammaAt + 4);
  restamp(bytes, 1);
  write_all(dir_ / "v1.fsaam", bytes);
  const AamModel r = AamModel::load(dir_ / "v1.fsaam");
  EXPECT_EQ(r.features.dog_gamma, 1.0f);
  EXPECT_EQ(r.features.lcn_sigma_px, FeatureConfig{}.lcn_sigma_px);
  EXPECT_EQ(r.features.canny_distance_px, 0.0f);
  EXPECT_EQ(r.features.canny_map, CannyMap::kBlurred);
  EXPECT_EQ(r.features.dog_k, model_.features.dog_k);
  EXPECT_EQ(r.features.canny_low, model_.features.canny_low);
  EXPECT_EQ(r.levels.size(), model_.levels.size());
  EXPECT_EQ(r.shape.mean(), model_.shape.mean());
}

TEST_F(AamModelFile, WrongMagicIsRejected) {
  auto bytes = read_all(file_);
  bytes[0] = 'X';
  write_all(dir_ / "magic.fsaam", bytes);
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "magic.fsaam"), ErrorCode::kModel, "not a facestream AAM model");
}

TEST_F(AamModelFile, WrongVersionIsRejected) {
  auto bytes = read_all(file_);
  bytes[8] = static_cast<char>(kAamModelVersion + 1);  // u32 version after the 8-byte magic
  write_all(dir_ / "version.fsaam", bytes);
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "version.fsaam"), ErrorCode::kModel,
                          fmt::format("version {}, this build reads versions 1 to {}", kAamModelVersion + 1, kAamModelVersion));
  bytes[8] = 0;
  write_all(dir_ / "version0.fsaam", bytes);
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "version0.fsaam"), ErrorCode::kModel, "version 0, this build reads");
}

TEST_F(AamModelFile, TruncatedFileIsRejected) {
  auto bytes = read_all(file_);
  bytes.resize(bytes.size() / 2);
  write_all(dir_ / "trunc.fsaam", bytes);
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "trunc.fsaam"), ErrorCode::kModel, "truncated");
  bytes.resize(10);
  write_all(dir_ / "header.fsaam", bytes);
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "header.fsaam"), ErrorCode::kModel, "truncated");
}

TEST_F(AamModelFile, ChecksumMismatchIsRejected) {
  auto bytes = read_all(file_);
  bytes[bytes.size() / 2] ^= 0x10;  // one flipped bit inside the payload
  write_all(dir_ / "crc.fsaam", bytes);
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "crc.fsaam"), ErrorCode::kModel, "checksum mismatch");
}

// A NaN passes every range and orthonormality check (comparisons with NaN
// are false), so the loader rejects any non-finite float, even in a file
// whose checksum is intact.
TEST_F(AamModelFile, NonFiniteValuesAreRejected) {
  AamModel nan_basis = model_;
  nan_basis.levels[1].appearance_basis[7] = std::numeric_limits<float>::quiet_NaN();
  nan_basis.save(dir_ / "nan.fsaam");
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "nan.fsaam"), ErrorCode::kModel,
                          "non-finite value nan at payload byte");
  AamModel inf_scale = model_;
  inf_scale.levels[0].frame_scale = std::numeric_limits<float>::infinity();
  inf_scale.save(dir_ / "inf.fsaam");
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "inf.fsaam"), ErrorCode::kModel, "non-finite value inf");
}

TEST_F(AamModelFile, MissingFileIsAnIoError) {
  EXPECT_FACESTREAM_ERROR(AamModel::load(dir_ / "none.fsaam"), ErrorCode::kIo, "none.fsaam");
}

TEST(Crc32, MatchesTheStandardCheckValue) {
  // The CRC-32 check value of "123456789" (IEEE 802.3 / zlib).
  EXPECT_EQ(crc32("123456789", 9), 0xCBF43926u);
}

}  // namespace
}  // namespace facestream
