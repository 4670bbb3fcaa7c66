// End-to-end: `imuctl calibrate {mag,gyro,accel}` on recordings this test writes (plain and
// gzip replay CSV) with planted sensor errors. Checks the written file against the planted
// values and through the daemon's own loader, the refusals (exit 65, naming what is missing,
// output untouched) and the usage errors.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>
#include <zlib.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "daemon/calibration_store.hpp"
#include "fusion/rotation.hpp"
#include "fusion/types.hpp"
#include "tests/support/sensor_constants.hpp"
#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools {
namespace {

using fusion::Mat3;
using fusion::Quat;
using fusion::Vec3;
namespace fs = std::filesystem;

using ::imu::test::kG;
constexpr double kPi = fusion::kPi;

using testing_support::RunResult;
using testing_support::slurp;

class CalibrateCommand : public test::ImuctlTest {};

// ---- A small recording generator ---------------------------------------------------------------

struct Row {
  double t = 0.0;
  Vec3 gyro, accel, field;
  bool has_field = true;
};

struct SensorErrors {
  Mat3 D_mag = Mat3::Identity();
  Vec3 hard_iron_uT = Vec3::Zero();
  Mat3 D_accel = Mat3::Identity();
  Vec3 accel_bias = Vec3::Zero();
  Vec3 gyro_bias = Vec3::Zero();
};

SensorErrors planted(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  SensorErrors e;
  const Mat3 Q = Quat(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
  e.D_mag = Q * Vec3(1 + 0.12 * u(rng), 1 + 0.12 * u(rng), 1 + 0.12 * u(rng)).asDiagonal() * Q.transpose();
  e.hard_iron_uT = Vec3(50 * u(rng), 50 * u(rng), 50 * u(rng));
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) e.D_accel(i, j) = i == j ? 1 + 0.03 * u(rng) : fusion::deg_to_rad(1.0) * u(rng);
  e.accel_bias = 0.3 * Vec3(u(rng), u(rng), u(rng));
  e.gyro_bias = 0.04 * Vec3(u(rng), u(rng), u(rng));
  return e;
}

// Orientation history -> sensor rows with the planted errors and MPU-9250-like noise; the
// magnetometer runs at half the rate (empty cells in between).
class Recorder {
 public:
  Recorder(const SensorErrors& e, std::uint64_t seed) : e_(e), rng_(seed) {}
  void emit(const Quat& q_world_from_sensor, const Vec3& rate_radps) {
    const double inc = fusion::deg_to_rad(40.0);
    const Vec3 field_world = 50.0 * Vec3(0.0, std::cos(inc), -std::sin(inc));
    const Vec3 up_world = Vec3::UnitZ();
    Row r;
    r.t = 0.01 * static_cast<double>(rows.size());
    r.gyro = rate_radps + e_.gyro_bias + noise(1.75e-3);
    r.accel = e_.D_accel * (kG * (q_world_from_sensor.conjugate() * up_world)) + e_.accel_bias + noise(0.077);
    r.field = e_.D_mag * (q_world_from_sensor.conjugate() * field_world) + e_.hard_iron_uT + noise(0.6);
    r.has_field = rows.size() % 2 == 0;
    rows.push_back(r);
  }
  std::vector<Row> rows;

 private:
  Vec3 noise(double s) { return s * Vec3(n_(rng_), n_(rng_), n_(rng_)); }
  SensorErrors e_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> n_{0.0, 1.0};
};

void tumble(Recorder& rec, int samples, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> f(0.04, 0.25), ph(0.0, 2 * kPi);
  double fr[3][2], p[3][2];
  for (int a = 0; a < 3; ++a)
    for (int k = 0; k < 2; ++k) {
      fr[a][k] = f(rng);
      p[a][k] = ph(rng);
    }
  Quat q = Quat::Identity();
  for (int i = 0; i < samples; ++i) {
    const double t = 0.01 * i;
    Vec3 w;
    for (int a = 0; a < 3; ++a)
      w(a) = std::sin(2 * kPi * fr[a][0] * t + p[a][0]) + std::sin(2 * kPi * fr[a][1] * t + p[a][1]);
    if (w.norm() > 0) q = (q * Quat(Eigen::AngleAxisd(w.norm() * 0.01, w.normalized()))).normalized();
    rec.emit(q, w);
  }
}

void turn_about(Recorder& rec, const Vec3& axis, int samples) {
  for (int i = 0; i < samples; ++i) {
    const double rate = 2.4 * kPi / (samples * 0.01);
    rec.emit(Quat(Eigen::AngleAxisd(rate * 0.01 * i, axis)), rate * axis);
  }
}

// The orientation that puts sensor face `face` up (0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z).
Quat face_up(int face) {
  Vec3 axis = Vec3::Zero();
  axis(face / 2) = face % 2 == 0 ? 1.0 : -1.0;
  return Quat::FromTwoVectors(axis, Vec3::UnitZ());
}

void face_tour(Recorder& rec, const std::vector<int>& faces) {
  for (std::size_t k = 0; k < faces.size(); ++k) {
    const Quat q = face_up(faces[k]);
    for (int i = 0; i < 300; ++i) rec.emit(q, Vec3::Zero());
    if (k + 1 == faces.size()) break;
    const Quat next = face_up(faces[k + 1]);
    for (int i = 0; i < 150; ++i) {
      const double x = (i + 0.5) / 150.0;
      rec.emit(q.slerp(x - std::sin(2 * kPi * x) / (2 * kPi), next), Vec3(0.8, -0.5, 0.3));
    }
  }
}

std::string csv_text(const std::vector<Row>& sensor0, const std::vector<Row>& sensor1) {
  std::ostringstream s;
  s.precision(9);
  s << "t";
  for (int k = 0; k < 2; ++k)
    for (const char* q : {"gyr", "acc", "mag"})
      for (const char* ax : {"x", "y", "z"}) s << "," << q << k << "_" << ax;
  s << "\n";
  for (std::size_t i = 0; i < sensor0.size(); ++i) {
    s << sensor0[i].t;
    for (const std::vector<Row>* rows : {&sensor0, &sensor1}) {
      const Row& r = (*rows)[i];
      for (const Vec3* v : {&r.gyro, &r.accel}) s << "," << v->x() << "," << v->y() << "," << v->z();
      if (r.has_field)
        s << "," << r.field.x() << "," << r.field.y() << "," << r.field.z();
      else
        s << ",,,";
    }
    s << "\n";
  }
  return s.str();
}

void write_plain(const std::string& p, const std::string& text) { std::ofstream(p) << text; }

void write_gzip(const std::string& p, const std::string& text) {
  gzFile f = gzopen(p.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(gzwrite(f, text.data(), static_cast<unsigned>(text.size())), static_cast<int>(text.size()));
  gzclose(f);
}

Vec3 yaml_vec(const YAML::Node& n) { return Vec3(n[0].as<double>(), n[1].as<double>(), n[2].as<double>()); }
Mat3 yaml_mat(const YAML::Node& n) {
  Mat3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = n[r][c].as<double>();
  return m;
}

// Sensor 0 carries other errors than sensor 1, so a wrong index cannot pass.
std::string two_sensor_csv(const SensorErrors& e1, void (*motion)(Recorder&), std::uint64_t seed) {
  Recorder r0(planted(seed + 1000), seed + 1);
  Recorder r1(e1, seed + 2);
  motion(r0);
  motion(r1);
  return csv_text(r0.rows, r1.rows);
}

// ---- Tests ---------------------------------------------------------------------------------------

TEST_F(CalibrateCommand, MagWritesTheContractFileFromAGzipRecording) {
  const SensorErrors e = planted(1);
  const std::string in = path("tumble.csv.gz");
  write_gzip(in, two_sensor_csv(
                     e, [](Recorder& r) { tumble(r, 4000, 77); }, 10));
  const std::string out = path("imu1.yaml");
  const RunResult r = run("calibrate mag --input '" + in + "' --sensor 1 --output '" + out + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;

  const YAML::Node y = YAML::LoadFile(out);
  const Vec3 b = yaml_vec(y["hard_iron_uT"]);
  const Mat3 A = yaml_mat(y["soft_iron"]);
  EXPECT_LT((b - e.hard_iron_uT).norm(), 0.4);
  const Mat3 AD = A * e.D_mag;
  EXPECT_LT((AD / std::cbrt(AD.determinant()) - Mat3::Identity()).norm(), 0.01);
  EXPECT_LT((A - A.transpose()).norm(), 1e-9);
  EXPECT_NEAR(y["residual_uT"].as<double>(), 0.6, 0.15);
  EXPECT_GE(y["coverage"].as<double>(), 0.8);
  EXPECT_NEAR(y["field_norm_uT"].as<double>(), 50.0 * std::cbrt(e.D_mag.determinant()), 0.3);
  EXPECT_EQ(y["samples"].as<int>(), 2000);  // magnetometer at half the row rate
  EXPECT_EQ(y["sensor"].as<int>(), 1);

  // The daemon reads the same numbers.
  const daemon::StoredCalibration stored = daemon::load_sensor_calibration_file(out);
  EXPECT_TRUE(stored.has_mag);
  EXPECT_LT((stored.calibration.hard_iron_uT - b).norm(), 1e-9);
  EXPECT_LT((stored.calibration.soft_iron - A).norm(), 1e-9);

  // Nothing but the output (and our captured streams) is left in the directory.
  for (const auto& entry : fs::directory_iterator(dir_)) {
    const std::string name = entry.path().filename().string();
    EXPECT_TRUE(name == "tumble.csv.gz" || name == "imu1.yaml" || name == "run-stdout.txt" || name == "run-stderr.txt")
        << name;
  }
}

TEST_F(CalibrateCommand, MagRefusesOneAxisDataAndLeavesTheOutputAlone) {
  const SensorErrors e = planted(2);
  const std::string in = path("flat.csv");
  write_plain(in, two_sensor_csv(
                      e, [](Recorder& r) { turn_about(r, Vec3::UnitZ(), 3000); }, 20));
  const std::string out = path("keep.yaml");
  write_plain(out, "hard_iron_uT: [1, 2, 3]\nsoft_iron: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n");
  const RunResult r = run("calibrate mag --input '" + in + "' --sensor 1 --output '" + out + "'");
  EXPECT_EQ(r.exit_code, 65) << r.err;
  EXPECT_NE(r.err.find("one axis"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("+z"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(out), "hard_iron_uT: [1, 2, 3]\nsoft_iron: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n");
}

TEST_F(CalibrateCommand, GyroAndAccelMergeIntoOneFile) {
  const SensorErrors e = planted(3);
  const std::string mag_in = path("tumble.csv");
  write_plain(mag_in, two_sensor_csv(
                          e, [](Recorder& r) { tumble(r, 4000, 78); }, 30));
  const std::string out = path("imu1.yaml");
  ASSERT_EQ(run("calibrate mag -i '" + mag_in + "' -s 1 -o '" + out + "'").exit_code, 0);

  // Gyro: 20 s still, then handled; only the still part counts.
  const std::string gyro_in = path("still.csv");
  write_plain(gyro_in, two_sensor_csv(
                           e,
                           [](Recorder& r) {
                             for (int i = 0; i < 2000; ++i) r.emit(face_up(4), Vec3::Zero());
                             tumble(r, 1000, 79);
                           },
                           31));
  RunResult r = run("calibrate gyro --input '" + gyro_in + "' --sensor 1 --output '" + out + "' --merge --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"ok\":true"), std::string::npos) << r.out;

  // Accel: the six faces.
  const std::string accel_in = path("faces.csv");
  write_plain(accel_in, two_sensor_csv(
                            e,
                            [](Recorder& rec) {
                              face_tour(rec, {4, 0, 2, 1, 3, 5});
                            },
                            32));
  r = run("calibrate accel --input '" + accel_in + "' --sensor 1 --output '" + out + "' --merge");
  ASSERT_EQ(r.exit_code, 0) << r.err;

  const YAML::Node y = YAML::LoadFile(out);
  // 2000 still samples: standard error 1.75e-3 / sqrt(2000) = 4e-5 rad/s; 3e-4 is > 7 sigma.
  EXPECT_LT((yaml_vec(y["gyro_bias_radps"]) - e.gyro_bias).cwiseAbs().maxCoeff(), 3e-4);
  // Six poses of 300 samples: the tolerances of the fusion accel test (bias 0.02 m/s^2,
  // correction entries 2e-3 diagonal / 5.2e-3 off-diagonal); faces here are exact.
  EXPECT_LT((yaml_vec(y["accel_bias_mps2"]) - e.accel_bias).cwiseAbs().maxCoeff(), 0.02);
  const Mat3 C = yaml_mat(y["accel_correction"]);
  const Mat3 E = C - e.D_accel.inverse();
  EXPECT_LT(E.diagonal().cwiseAbs().maxCoeff(), 2e-3);
  EXPECT_LT(E.cwiseAbs().maxCoeff(), 5.2e-3);
  EXPECT_EQ(y["accel_poses"].as<int>(), 6);
  // The mag keys survived both merges.
  EXPECT_LT((yaml_vec(y["hard_iron_uT"]) - e.hard_iron_uT).norm(), 0.4);

  const daemon::StoredCalibration stored = daemon::load_sensor_calibration_file(out);
  EXPECT_TRUE(stored.has_gyro && stored.has_accel && stored.has_mag);
  EXPECT_LT((stored.calibration.accel_correction - C).norm(), 1e-9);
}

TEST_F(CalibrateCommand, AccelAndGyroRefusalsNameWhatIsMissing) {
  const SensorErrors e = planted(4);
  const std::string in = path("four_faces.csv");
  write_plain(in, two_sensor_csv(
                      e,
                      [](Recorder& rec) {
                        face_tour(rec, {0, 1, 2, 5});
                      },
                      40));
  RunResult r = run("calibrate accel --input '" + in + "' --sensor 1 --output '" + path("a.yaml") + "'");
  EXPECT_EQ(r.exit_code, 65);
  EXPECT_NE(r.err.find("-y up"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("+z up"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("-x up"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(path("a.yaml")));

  const std::string moving = path("moving.csv");
  write_plain(moving, two_sensor_csv(
                          e, [](Recorder& rec) { tumble(rec, 2000, 80); }, 41));
  r = run("calibrate gyro --input '" + moving + "' --sensor 1 --output '" + path("g.yaml") + "'");
  EXPECT_EQ(r.exit_code, 65);
  EXPECT_NE(r.err.find("not still"), std::string::npos) << r.err;
}

TEST_F(CalibrateCommand, UsageAndInputErrors) {
  RunResult r = run("calibrate mag --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("Example"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--input"), std::string::npos);

  EXPECT_EQ(run("calibrate").exit_code, 2);
  r = run("calibrate mag --output '" + path("x.yaml") + "'");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--input"), std::string::npos) << r.err;
  EXPECT_EQ(run("calibrate mag --input x.csv").exit_code, 2);  // no --output
  EXPECT_EQ(run("calibrate mag --input x.csv --output y.yaml --sensor 9").exit_code, 2);

  r = run("calibrate mag --input '" + path("absent.csv") + "' --output '" + path("x.yaml") + "'");
  EXPECT_EQ(r.exit_code, 66) << r.err;

  // A cell that is not a number: refused naming the line.
  const std::string bad = path("bad.csv");
  write_plain(bad,
              "t,gyr0_x,gyr0_y,gyr0_z,acc0_x,acc0_y,acc0_z,mag0_x,mag0_y,mag0_z\n"
              "0.00,0,0,0,0,0,9.8,20,0,-30\n"
              "0.01,0,0,0,0,0,9.8,oops,0,-30\n");
  r = run("calibrate mag --input '" + bad + "' --output '" + path("x.yaml") + "'");
  EXPECT_EQ(r.exit_code, 65);
  EXPECT_NE(r.err.find("3"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(path("x.yaml")));

  // No magnetometer columns for the sensor asked for.
  const std::string nomag = path("nomag.csv");
  write_plain(nomag, "t,gyr0_x,gyr0_y,gyr0_z,acc0_x,acc0_y,acc0_z\n0,0,0,0,0,0,9.8\n");
  r = run("calibrate mag --input '" + nomag + "' --output '" + path("x.yaml") + "'");
  EXPECT_EQ(r.exit_code, 65);
  EXPECT_NE(r.err.find("mag0_x"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace imu::tools
