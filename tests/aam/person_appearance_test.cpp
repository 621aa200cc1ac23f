// adapt_mean_appearance: a person-specific AAM from a generic one, on IMM.
#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "facestream/aam/aam_training.h"
#include "facestream/aam/ic_aam_fitter.h"
#include "imm_subset.h"
#include "test_support.h"

namespace facestream {
namespace {

float max_abs_difference(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  float worst = 0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) worst = std::max(worst, std::abs(a[i] - b[i]));
  return worst;
}

float max_abs(const std::vector<float>& a) {
  float worst = 0;
  for (float v : a) worst = std::max(worst, std::abs(v));
  return worst;
}

// The training set's own appearances average to the PCA mean the model was
// trained with, so adapting to all of them with blend 1 must give back the
// trained model: the same mean, and the same project-out update and prior,
// which pins down the shape prior's recovery from the stored matrices.
TEST(PersonAppearance, AdaptingToTheTrainingSetGivesBackTheTrainedModel) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto images = test::load_imm(imm, 1, 6, {1, 2, 6});
  const std::vector<AamTrainingSample> samples = test::as_training(images);
  AamTrainingConfig c;
  c.variant = FeatureVariant::kIntensity;
  c.appearance_residual_variance = 10.0;
  const AamModel generic = train_aam(samples, c);
  const AamModel same = adapt_mean_appearance(generic, samples, 1.0);
  ASSERT_EQ(same.levels.size(), generic.levels.size());
  for (std::size_t l = 0; l < generic.levels.size(); ++l) {
    const AamLevel& a = generic.levels[l];
    const AamLevel& b = same.levels[l];
    EXPECT_LT(max_abs_difference(a.mean_appearance, b.mean_appearance), 1e-5f * max_abs(a.mean_appearance)) << "level " << l;
    EXPECT_LT(max_abs_difference(a.update_matrix, b.update_matrix), 1e-3f * max_abs(a.update_matrix)) << "level " << l;
    EXPECT_LT(max_abs_difference(a.prior_matrix, b.prior_matrix), 1e-3f * max_abs(a.prior_matrix)) << "level " << l;
    EXPECT_EQ(a.appearance_basis, b.appearance_basis) << "level " << l;
  }
  // Blend 0 is the generic model, untouched.
  const AamModel copy = adapt_mean_appearance(generic, samples, 0.0);
  EXPECT_EQ(copy.levels[0].update_matrix, generic.levels[0].update_matrix);
  EXPECT_THROW(adapt_mean_appearance(generic, samples, 1.5), std::invalid_argument);
  std::vector<AamTrainingSample> wrong = {samples.front()};
  wrong.front().landmarks.x.pop_back();
  wrong.front().landmarks.y.pop_back();
  EXPECT_THROW(adapt_mean_appearance(generic, wrong, 0.5), std::invalid_argument);
}

// Gross, Matthews & Baker (2005): a generic AAM fits a face outside its
// training set worse than one built on that face. Here the person's model
// is the generic one with its mean appearance moved half-way to a single
// neutral frontal photo of the person (IMM type 1) at its landmarks, as
// the multi-view tracker learns it from its neutral calibration frames.
// It then fits the same person's expressions (types 2 and 6: a smile, an
// arbitrary one) from perturbed starts closer to the truth than the
// generic model does.
TEST(PersonAppearance, APersonsOwnAppearanceFitsThatPersonsExpressionsCloser) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto training = test::load_imm(imm, 1, 20, {1, 2, 6});
  AamTrainingConfig c;
  c.variant = FeatureVariant::kIntensity;
  const auto generic = std::make_shared<const AamModel>(train_aam(test::as_training(training), c));
  const IcAamFitter generic_fitter(generic, IcAamFitter::Config{});
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  double error_generic = 0, error_person = 0;
  int fits = 0, person_better = 0, people = 0;
  for (int subject = 21; subject <= 32; ++subject) {  // people the generic model has not seen
    const auto neutral = test::load_imm(imm, subject, subject, {1});
    const auto expressions = test::load_imm(imm, subject, subject, {2, 6});
    if (neutral.empty() || expressions.empty()) continue;
    ++people;
    const auto person = std::make_shared<const AamModel>(adapt_mean_appearance(*generic, test::as_training(neutral), 0.5));
    const IcAamFitter person_fitter(person, IcAamFitter::Config{});
    for (const test::ImmImage& im : expressions) {
      // The start: the truth shifted (4, -3) px and scaled 3 %, plus 1.5 px per point.
      std::vector<float> xy = im.truth.interleaved();
      float cx = 0, cy = 0;
      for (std::size_t i = 0; i < xy.size(); i += 2) cx += xy[i], cy += xy[i + 1];
      cx /= static_cast<float>(xy.size() / 2);
      cy /= static_cast<float>(xy.size() / 2);
      for (std::size_t i = 0; i < xy.size(); i += 2) {
        xy[i] = cx + 1.03f * (xy[i] - cx) + 4.0f + 1.5f * noise(rng);
        xy[i + 1] = cy + 1.03f * (xy[i + 1] - cy) - 3.0f + 1.5f * noise(rng);
      }
      const Landmarks start = Landmarks::from_interleaved(xy);
      const AamFitResult g = generic_fitter.fit(im.gray, start);
      const AamFitResult p = person_fitter.fit(im.gray, start);
      ASSERT_FALSE(g.landmarks.empty());
      ASSERT_FALSE(p.landmarks.empty());
      const double eg = test::mean_error_px(g.landmarks, im.truth), ep = test::mean_error_px(p.landmarks, im.truth);
      error_generic += eg;
      error_person += ep;
      person_better += ep < eg;
      ++fits;
    }
  }
  ASSERT_GE(people, 10);
  error_generic /= fits;
  error_person /= fits;
  std::printf("%d expressions of %d unseen people: generic AAM %.2f px, with the person's neutral appearance %.2f px "
              "(closer in %d)\n",
              fits, people, error_generic, error_person, person_better);
  EXPECT_LT(error_person, 0.95 * error_generic);
  EXPECT_GT(person_better, fits / 2);
}

}  // namespace
}  // namespace facestream
