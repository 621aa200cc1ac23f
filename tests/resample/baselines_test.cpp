// Tests of the baseline simplifiers.
#include "facestream/resample/baselines.h"

#include <algorithm>
#include <set>

#include <gtest/gtest.h>

#include "synthetic_clouds.h"
#include "test_support.h"

namespace facestream {
namespace {

void expect_valid_subset(const std::vector<std::uint32_t>& idx, std::size_t count, std::size_t n) {
  EXPECT_EQ(idx.size(), count);
  EXPECT_TRUE(std::is_sorted(idx.begin(), idx.end()));
  EXPECT_EQ(std::set<std::uint32_t>(idx.begin(), idx.end()).size(), idx.size()) << "no duplicates";
  if (!idx.empty()) {
    EXPECT_LT(idx.back(), n);
  }
}

TEST(Baselines, EveryMethodReturnsExactlyTheCount) {
  const Surfels cloud = test::sphere(40000, 0.1f, 1);
  const BaselineConfig config;
  for (const std::size_t count : {500u, 4000u}) {
    expect_valid_subset(uniform_random_simplify(cloud, count, config).indices, count, cloud.size());
    const BaselineSampling voxel = voxel_grid_simplify(cloud, count, config);
    expect_valid_subset(voxel.indices, count, cloud.size());
    EXPECT_LE(voxel.adjusted, count / 50) << "the voxel search lands close to the count";
    const BaselineSampling poisson = poisson_disk_simplify(cloud, count, config);
    expect_valid_subset(poisson.indices, count, cloud.size());
    EXPECT_GT(poisson.parameter_mm, 0.0f);
  }
}

// Whatever count is asked for, no random top-up: a short last pass gives way
// to the first `count` darts of a pass that overshot, so every pair keeps the
// reported radius.
TEST(Baselines, PoissonDiskKeepsItsRadius) {
  const Surfels cloud = test::plane_patch(30000, 0.1f, 2);
  for (const std::size_t count : {300u, 700u, 1000u, 1500u, 2300u}) {
    const BaselineSampling got = poisson_disk_simplify(cloud, count, {});
    ASSERT_EQ(got.indices.size(), count);
    EXPECT_EQ(got.adjusted, 0u) << count;
    const float r = got.parameter_mm * 1e-3f;
    for (std::size_t a = 0; a < got.indices.size(); ++a)
      for (std::size_t b = a + 1; b < got.indices.size(); ++b)
        ASSERT_GE(glm::length(cloud.positions[got.indices[a]] - cloud.positions[got.indices[b]]), r * 0.999f)
            << count;
  }
}

TEST(Baselines, SameSeedSameOutput) {
  const Surfels cloud = test::plane_patch(10000, 0.1f, 3);
  EXPECT_EQ(uniform_random_simplify(cloud, 100, {}).indices, uniform_random_simplify(cloud, 100, {}).indices);
  EXPECT_EQ(poisson_disk_simplify(cloud, 100, {}).indices, poisson_disk_simplify(cloud, 100, {}).indices);
}

TEST(Baselines, RejectBadInput) {
  EXPECT_FACESTREAM_ERROR(uniform_random_simplify(Surfels{}, 1, {}), ErrorCode::kInput, "empty");
  const Surfels cloud = test::plane_patch(10, 0.1f, 3);
  EXPECT_FACESTREAM_ERROR(voxel_grid_simplify(cloud, 11, {}), ErrorCode::kInput, "outside [1, 10]");
  Surfels nan_cloud = cloud;
  nan_cloud.positions[2].x = std::nanf("");
  EXPECT_FACESTREAM_ERROR(poisson_disk_simplify(nan_cloud, 5, {}), ErrorCode::kInput, "point 2");
}

}  // namespace
}  // namespace facestream
