// `imuctl evaluate`: known answers on planted errors (a constant world-frame rotation applied
// to a moving truth gives exactly that heading/inclination error), --skip-s, the BROAD
// `movement` column, refusals.
#include <cmath>
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>

#include "fusion/rotation.hpp"
#include "fusion/types.hpp"
#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools::test {
namespace {

using fusion::Quat;
using fusion::Vec3;

// A truth that turns about all axes, 100 Hz for `seconds`; the estimate is
// e(t) · truth(t) with e = `early` before t = 5 s and `late` after.
void write_pair(const std::string& out_path, const std::string& truth_path, const Quat& early, const Quat& late,
                bool with_movement = false) {
  std::string truth = with_movement ? "t,qw,qx,qy,qz,movement\n" : "t,qw,qx,qy,qz\n";
  std::string out = "t,qw,qx,qy,qz,yaw_deg\n";
  char buf[256];
  for (int i = 0; i < 2000; ++i) {
    const double t = 0.01 * i;
    const Quat q_true =
        Quat(Eigen::AngleAxisd(0.7 * t, Vec3::UnitZ()) * Eigen::AngleAxisd(0.4 * std::sin(t), Vec3::UnitY()) *
             Eigen::AngleAxisd(0.9 * std::cos(0.5 * t), Vec3::UnitX()))
            .normalized();
    const Quat q_est = ((t < 5.0 ? early : late) * q_true).normalized();
    if (with_movement) {
      std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g,%.17g,%.17g,%d\n", t, q_true.w(), q_true.x(), q_true.y(),
                    q_true.z(), t < 10.0 ? 1 : 0);
    } else {
      std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g,%.17g,%.17g\n", t, q_true.w(), q_true.x(), q_true.y(),
                    q_true.z());
    }
    truth += buf;
    // The estimate sign-flipped on odd rows: q and -q are one attitude.
    const double s = (i % 2) ? -1.0 : 1.0;
    std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g,%.17g,%.17g,0\n", t, s * q_est.w(), s * q_est.x(), s * q_est.y(),
                  s * q_est.z());
    out += buf;
  }
  write_text(out_path, out);
  write_text(truth_path, truth);
}

Quat about(const Vec3& axis, double deg) { return Quat(Eigen::AngleAxisd(fusion::deg_to_rad(deg), axis.normalized())); }

class EvaluateCommand : public ImuctlTest {
 protected:
  nlohmann::json score(const std::string& extra = "") {
    const RunResult r =
        run("evaluate --output " + path("out.csv") + " --truth " + path("truth.csv") + " --json " + extra);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return r.exit_code == 0 ? nlohmann::json::parse(r.out) : nlohmann::json::object();
  }
};

TEST_F(EvaluateCommand, PlantedHeadingErrorIsPureHeading) {
  write_pair(path("out.csv"), path("truth.csv"), about(Vec3::UnitZ(), 2.0), about(Vec3::UnitZ(), 2.0));
  const auto j = score();
  EXPECT_NEAR(j["total_deg"].get<double>(), 2.0, 1e-6);
  EXPECT_NEAR(j["heading_deg"].get<double>(), 2.0, 1e-6);
  EXPECT_NEAR(j["inclination_deg"].get<double>(), 0.0, 1e-5);
  EXPECT_EQ(j["samples"].get<int>(), 2000);
  EXPECT_EQ(j["unmatched"].get<int>(), 0);
}

TEST_F(EvaluateCommand, PlantedTiltErrorIsPureInclination) {
  write_pair(path("out.csv"), path("truth.csv"), about(Vec3(1, 1, 0), 3.0), about(Vec3(1, 1, 0), 3.0));
  const auto j = score();
  EXPECT_NEAR(j["total_deg"].get<double>(), 3.0, 1e-6);
  EXPECT_NEAR(j["heading_deg"].get<double>(), 0.0, 1e-5);
  EXPECT_NEAR(j["inclination_deg"].get<double>(), 3.0, 1e-6);
}

TEST_F(EvaluateCommand, SigmaRatioIsTheErrorOverTheReportedSigmaPerWorldAxis) {
  // Each row's error is a world-frame rotation vector of exactly twice its reported sigma on
  // every axis (signs varying, magnitudes changing row by row): every ratio is 2.
  std::string truth = "t,qw,qx,qy,qz\n";
  std::string out = "t,qw,qx,qy,qz,att_sigma_x_deg,att_sigma_y_deg,att_sigma_z_deg\n";
  char buf[512];
  for (int i = 0; i < 1000; ++i) {
    const double t = 0.01 * i;
    const Quat q_true =
        Quat(Eigen::AngleAxisd(0.7 * t, Vec3::UnitZ()) * Eigen::AngleAxisd(0.3 * std::sin(t), Vec3::UnitX()));
    const Vec3 sigma_deg(0.5 + 0.2 * std::sin(0.1 * i), 1.0 + 0.5 * std::cos(0.07 * i), 2.0 + std::sin(0.03 * i));
    const Vec3 sign((i % 2) ? 1.0 : -1.0, (i % 3) ? 1.0 : -1.0, (i % 5) ? -1.0 : 1.0);
    const Vec3 error_rad = fusion::deg_to_rad(1.0) * 2.0 * sigma_deg.cwiseProduct(sign);
    const Quat e(Eigen::AngleAxisd(error_rad.norm(), error_rad.normalized()));
    const Quat q_est = (e * q_true).normalized();
    std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g,%.17g,%.17g\n", t, q_true.w(), q_true.x(), q_true.y(),
                  q_true.z());
    truth += buf;
    std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", t, q_est.w(), q_est.x(),
                  q_est.y(), q_est.z(), sigma_deg.x(), sigma_deg.y(), sigma_deg.z());
    out += buf;
  }
  write_text(path("out.csv"), out);
  write_text(path("truth.csv"), truth);
  const auto j = score();
  ASSERT_TRUE(j.contains("sigma_ratio")) << j.dump();
  for (const char* axis : {"x", "y", "z", "total"})
    EXPECT_NEAR(j["sigma_ratio"][axis].get<double>(), 2.0, 1e-9) << axis;
  EXPECT_EQ(j["sigma_ratio"]["samples"].get<int>(), 1000);
  // The text output carries it too.
  const RunResult text = run("evaluate --output " + path("out.csv") + " --truth " + path("truth.csv"));
  EXPECT_NE(text.out.find("total 2.000"), std::string::npos) << text.out;
}

TEST_F(EvaluateCommand, NoSigmaColumnsNoSigmaRatio) {
  write_pair(path("out.csv"), path("truth.csv"), about(Vec3::UnitZ(), 2.0), about(Vec3::UnitZ(), 2.0));
  EXPECT_FALSE(score().contains("sigma_ratio"));
}

TEST_F(EvaluateCommand, SkipLeavesOutTheStart) {
  // 10 deg of heading error for the first 5 s, 1 deg after: all rows give
  // sqrt((500·100 + 1500·1)/2000) = 5.074 deg; skipping 5 s leaves the 1 deg.
  write_pair(path("out.csv"), path("truth.csv"), about(Vec3::UnitZ(), 10.0), about(Vec3::UnitZ(), 1.0));
  EXPECT_NEAR(score()["total_deg"].get<double>(), std::sqrt((500.0 * 100.0 + 1500.0) / 2000.0), 1e-5);
  const auto skipped = score("--skip-s 5");
  EXPECT_NEAR(skipped["total_deg"].get<double>(), 1.0, 1e-6);
  EXPECT_EQ(skipped["samples"].get<int>(), 1500);
}

TEST_F(EvaluateCommand, MovementColumnSelectsTheScoredPhase) {
  // BROAD: only rows with movement = 1 (t < 10 s here) are scored.
  write_pair(path("out.csv"), path("truth.csv"), about(Vec3::UnitX(), 4.0), about(Vec3::UnitX(), 2.0), true);
  const auto j = score();
  EXPECT_EQ(j["samples"].get<int>(), 1000);
  EXPECT_NEAR(j["total_deg"].get<double>(), std::sqrt((500.0 * 16.0 + 500.0 * 4.0) / 1000.0), 1e-5);
  // The human form prints the same numbers.
  const RunResult text = run("evaluate --output " + path("out.csv") + " --truth " + path("truth.csv"));
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("total"), std::string::npos) << text.out;
}

TEST_F(EvaluateCommand, RefusesBadInputNamingLineAndColumn) {
  write_text(path("out.csv"), "t,qw,qx,qz\n0,1,0,0\n");
  write_text(path("truth.csv"), "t,qw,qx,qy,qz\n0,1,0,0,0\n0.01,1,0,zero,0\n");
  RunResult r = run("evaluate --output " + path("out.csv") + " --truth " + path("truth.csv"));
  EXPECT_EQ(r.exit_code, 65);
  EXPECT_NE(r.err.find("out.csv:1: column 'qy'"), std::string::npos) << r.err;
  write_text(path("out.csv"), "t,qw,qx,qy,qz\n0,1,0,0,0\n");
  r = run("evaluate --output " + path("out.csv") + " --truth " + path("truth.csv"));
  EXPECT_EQ(r.exit_code, 65);
  EXPECT_NE(r.err.find("truth.csv:3: column 'qy'"), std::string::npos) << r.err;
  // Nothing to score: every truth sample skipped.
  write_text(path("truth.csv"), "t,qw,qx,qy,qz\n0,1,0,0,0\n");
  r = run("evaluate --output " + path("out.csv") + " --truth " + path("truth.csv") + " --skip-s 5");
  EXPECT_EQ(r.exit_code, 65);
  EXPECT_EQ(run("evaluate --truth " + path("truth.csv")).exit_code, 2);
}

}  // namespace
}  // namespace imu::tools::test
