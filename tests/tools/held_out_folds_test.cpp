// accuracy_benchmark --folds/--fit's choice (tools::choose_held_out): each fold's point is the
// best on the other folds' trials and is scored on the fold's own; the covariance's score
// (tools::sigma_dishonesty) that --fit-score sigma chooses by.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "tools/imuctl/offline_run.hpp"

namespace imu::tools::test {
namespace {

TEST(HeldOutFolds, OnAGridOfOneValueHeldOutEqualsInSamplePerTrial) {
  const std::vector<std::vector<double>> score = {{1.3, 0.7, 2.9, 1.1, 0.4, 3.3, 1.8}};
  const std::vector<int> fold_of = {0, 1, 2, 0, 1, 2, 0};
  const HeldOutChoice c = choose_held_out(score, fold_of);
  EXPECT_EQ(c.in_sample_point, 0u);
  ASSERT_EQ(c.chosen_point.size(), 3u);
  for (std::size_t f = 0; f < 3; ++f) EXPECT_EQ(c.chosen_point[f], 0u) << f;
  ASSERT_EQ(c.held_out.size(), fold_of.size());
  for (std::size_t t = 0; t < fold_of.size(); ++t) EXPECT_EQ(c.held_out[t], score[c.in_sample_point][t]) << t;
}

TEST(HeldOutFolds, AFoldIsScoredWithThePointBestOnTheOtherTrials) {
  // Point 1 is best on trials 0-2 (fold 0 and 1 train on them), point 0 on trial 3 alone, and
  // point 1 is best overall.
  const std::vector<std::vector<double>> score = {{2.0, 2.0, 2.0, 0.5},   // mean 1.625
                                                  {1.0, 1.0, 1.0, 3.0}};  // mean 1.5
  const std::vector<int> fold_of = {0, 1, 0, 1};
  const HeldOutChoice c = choose_held_out(score, fold_of);
  EXPECT_EQ(c.in_sample_point, 1u);
  // Fold 0 (trials 0, 2) trains on trials 1 and 3: point 0 mean 1.25, point 1 mean 2.0.
  EXPECT_EQ(c.chosen_point[0], 0u);
  // Fold 1 (trials 1, 3) trains on trials 0 and 2: point 1.
  EXPECT_EQ(c.chosen_point[1], 1u);
  EXPECT_EQ(c.held_out, (std::vector<double>{2.0, 1.0, 2.0, 3.0}));
}

TEST(HeldOutFolds, OfEqualPointsTheOneKeepingMoreDefaultsIsChosen) {
  // Trials 0 and 1 do not exercise the key that tells points 0-2 apart (they score alike
  // there); trial 2 does, and favours point 2. Point 1 keeps every default.
  const std::vector<std::vector<double>> score = {{1.0, 1.0, 2.0}, {1.0, 1.0, 1.5}, {1.0, 1.0, 0.5}};
  const std::vector<int> fold_of = {0, 0, 1};
  const std::vector<int> agreement = {1, 2, 1};
  const HeldOutChoice c = choose_held_out(score, fold_of, agreement);
  EXPECT_EQ(c.chosen_point[1], 1u);  // trained on trials 0 and 1: all equal, the defaults kept
  EXPECT_EQ(c.chosen_point[0], 2u);  // trained on trial 2: best there, defaults or not
  EXPECT_EQ(c.in_sample_point, 2u);
  EXPECT_EQ(c.held_out[2], 1.5);
  // Without the agreement the first of equals is chosen.
  EXPECT_EQ(choose_held_out(score, fold_of).chosen_point[1], 0u);
}

TEST(HeldOutFolds, RefusesAnEmptyGridOrARowOrAnAgreementOfTheWrongSize) {
  EXPECT_THROW(choose_held_out({}, {0, 1}), std::invalid_argument);
  EXPECT_THROW(choose_held_out({{1.0, 2.0}, {1.0}}, {0, 1}), std::invalid_argument);
  EXPECT_THROW(choose_held_out({{1.0, 2.0}, {1.0, 2.0}}, {0, 1}, {1}), std::invalid_argument);
}

TEST(HeldOutFolds, TheCovarianceScoreIsZeroWhenHonestAndEvenInOverAndUnderClaiming) {
  SigmaRatio honest;
  honest.axis = {1.0, 1.0, 1.0};
  EXPECT_DOUBLE_EQ(sigma_dishonesty(honest), 0.0);
  SigmaRatio tight, loose;
  tight.axis = {2.0, 1.0, 1.0};  // the x error twice what the filter claims
  loose.axis = {0.5, 1.0, 1.0};  // half of it
  EXPECT_NEAR(sigma_dishonesty(tight), std::log(2.0) / 3.0, 1e-12);
  EXPECT_NEAR(sigma_dishonesty(loose), sigma_dishonesty(tight), 1e-12);
  // One axis badly off is worse than all a little off.
  SigmaRatio spread;
  spread.axis = {1.2, 1.2, 1.2};
  EXPECT_LT(sigma_dishonesty(spread), sigma_dishonesty(tight));
}

}  // namespace
}  // namespace imu::tools::test
