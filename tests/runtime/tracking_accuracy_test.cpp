// The accuracy report's statistics (runtime/graph tracking_accuracy.h) on
// made-up traces whose answers are worked out by hand.
#include <gtest/gtest.h>

#include <vector>

#include "facestream/runtime/tracking_accuracy.h"

namespace facestream {
namespace {

TEST(PearsonR, HandWorkedValue) {
  // Both means 2.5; deviations (−1.5, −.5, .5, 1.5) and (−1.5, .5, −.5, 1.5):
  // Σdxdy = 4, Σdx² = Σdy² = 5, so r = 4 / 5.
  const auto r = pearson_r({1, 2, 3, 4}, {1, 3, 2, 4});
  ASSERT_TRUE(r);
  EXPECT_NEAR(*r, 0.8, 1e-12);
}

TEST(PearsonR, ScaleAndOffsetDoNotMatterSignDoes) {
  const std::vector<double> truth{0.0, 0.2, 0.7, 0.4, 0.1};
  std::vector<double> scaled, flipped;
  for (double t : truth) scaled.push_back(0.3 * t + 0.05), flipped.push_back(1.0 - 2.0 * t);
  EXPECT_NEAR(*pearson_r(scaled, truth), 1.0, 1e-12);
  EXPECT_NEAR(*pearson_r(flipped, truth), -1.0, 1e-12);
}

TEST(PearsonR, ConstantOrShortTracesHaveNone) {
  // An estimate stuck at 0 has no correlation with anything, and neither do
  // mismatched or single-frame traces.
  EXPECT_FALSE(pearson_r({0, 0, 0, 0}, {0.1, 0.5, 0.2, 0.0}));
  EXPECT_FALSE(pearson_r({0.1, 0.5, 0.2, 0.0}, {0.3, 0.3, 0.3, 0.3}));
  EXPECT_FALSE(pearson_r({1, 2, 3}, {1, 2}));
  EXPECT_FALSE(pearson_r({1}, {1}));
}

TEST(PercentileNearestRank, TwentyValues) {
  std::vector<double> v;
  for (int i = 20; i >= 1; --i) v.push_back(i);  // unsorted on purpose
  EXPECT_EQ(percentile_nearest_rank(v, 95), 19);  // rank ceil(0.95 · 20) = 19
  EXPECT_EQ(percentile_nearest_rank(v, 50), 10);
  EXPECT_EQ(percentile_nearest_rank(v, 100), 20);
  EXPECT_EQ(percentile_nearest_rank(v, 0), 1);
  EXPECT_EQ(percentile_nearest_rank({7.5}, 95), 7.5);
  EXPECT_EQ(percentile_nearest_rank({}, 95), 0);
}

TEST(NeutralMaxOffWeight, OnlyFramesAtRestCount) {
  // Two fitted shapes; the third truth column is a shape the fit lacks.
  const std::vector<std::vector<double>> truth{
      {0.00, 0.01, 0.00},  // at rest
      {0.50, 0.00, 0.00},  // shape 0 on: not neutral, its 0.9 must not count
      {0.04, 0.00, 0.01},  // at rest (every truth < 0.05)
      {0.00, 0.00, 0.20},  // the unfitted shape is on: not neutral
  };
  const std::vector<std::vector<double>> fitted{{0.10, 0.02}, {0.90, 0.30}, {0.00, 0.12}, {0.70, 0.70}};
  std::size_t neutral = 99;
  const auto worst = neutral_max_off_weight(truth, fitted, kShapeOffBelow, neutral);
  EXPECT_EQ(neutral, 2u);
  ASSERT_TRUE(worst);
  EXPECT_DOUBLE_EQ(*worst, 0.12);
}

TEST(NeutralMaxOffWeight, NoNeutralFrameGivesNone) {
  std::size_t neutral = 99;
  EXPECT_FALSE(neutral_max_off_weight({{0.3, 0.0}}, {{0.1, 0.1}}, kShapeOffBelow, neutral));
  EXPECT_EQ(neutral, 0u);
  EXPECT_FALSE(neutral_max_off_weight({}, {}, kShapeOffBelow, neutral));
}

TEST(NeutralMaxOffWeight, ThresholdIsExclusive) {
  // A truth of exactly 0.05 is "on" (off means below 0.05).
  std::size_t neutral = 0;
  EXPECT_FALSE(neutral_max_off_weight({{0.05}}, {{0.4}}, 0.05, neutral));
}

}  // namespace
}  // namespace facestream
