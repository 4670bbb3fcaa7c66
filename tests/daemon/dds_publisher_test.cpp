// The publisher's topics on loopback DDS: ROS 2 type and topic names, both ROS QoS profiles
// matched, covariances filled, late joiners getting health.
#include "daemon/dds_publisher.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "ImuFusion.h"
#include "RosSensorMsgs.h"
#include "daemon/dds_reader.hpp"

namespace {

using namespace imu::daemon;
using namespace std::chrono_literals;

constexpr int kDomain = 41;  // this executable's own domain: no cross-talk with other tests

CycleRecord make_record(std::uint64_t cycle) {
  CycleRecord r;
  r.cycle = cycle;
  r.t_s = 100.0 + 0.01 * static_cast<double>(cycle);
  r.initialised = true;
  const double half = 0.25;  // 30 deg about z... any unit quaternion will do
  r.q_world_from_board[0] = std::cos(half);
  r.q_world_from_board[3] = std::sin(half);
  for (int i = 0; i < 9; i += 4) r.attitude_cov_rad2[i] = 1e-4;
  r.angular_velocity_radps[2] = 0.5;
  r.accel_mps2[2] = 9.81;
  r.field_uT[1] = 20.0;
  r.field_uT[2] = -44.0;
  r.has_field = true;
  r.gyro_noise_var_radps2 = 3e-6;
  r.accel_noise_var_mps2sq = 6e-3;
  r.field_noise_var_uT2 = 0.36;
  r.sensor_count = 2;
  r.sensors_used_mask = 0x3;
  for (int k = 0; k < 2; ++k) {
    r.sensors[k].has_gyro = r.sensors[k].has_accel = true;
    r.sensors[k].gyro_radps[0] = 0.1 * (k + 1);
    r.sensors[k].state = SensorState::ok;
  }
  return r;
}

// Publishes until `pred` is satisfied or the bound runs out.
template <typename Pred>
bool publish_until(DdsPublisher& pub, Pred pred, int max_cycles = 300) {
  for (int i = 0; i < max_cycles; ++i) {
    pub.publish_cycle(make_record(static_cast<std::uint64_t>(i)), 1'700'000'000'000'000'000LL + i * 10'000'000LL);
    if (pred()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return false;
}

TEST(DdsPublisher, RosImuReachesSensorDataAndDefaultProfileSubscribers) {
  DdsPublisherOptions options;
  options.domain_id = kDomain;
  options.frame_id = "board_link";
  options.sensor_names = {"imu0", "imu1"};
  DdsPublisher publisher(options);

  dds_qos_t* sensor_qos = make_stream_reader_qos(false, 5);   // ROS sensor-data profile
  dds_qos_t* default_qos = make_stream_reader_qos(true, 10);  // ROS default profile
  DdsReader<sensor_msgs_msg_dds__Imu_> sensor_reader(&sensor_msgs_msg_dds__Imu__desc, "rt/imu/data", sensor_qos,
                                                     kDomain);
  DdsReader<sensor_msgs_msg_dds__Imu_> default_reader(&sensor_msgs_msg_dds__Imu__desc, "rt/imu/data", default_qos,
                                                      kDomain);
  dds_delete_qos(sensor_qos);
  dds_delete_qos(default_qos);
  EXPECT_STREQ(sensor_msgs_msg_dds__Imu__desc.m_typename, "sensor_msgs::msg::dds_::Imu_");

  ASSERT_TRUE(publish_until(publisher, [&] { return publisher.subscribers().imu >= 2; }))
      << "both ROS QoS profiles must match the writer";
  publish_until(
      publisher, [] { return false; }, 5);

  for (auto* reader : {&sensor_reader, &default_reader}) {
    const sensor_msgs_msg_dds__Imu_* imu = reader->take(2000ms);
    ASSERT_NE(imu, nullptr);
    EXPECT_STREQ(imu->header.frame_id, "board_link");
    const double norm = std::sqrt(imu->orientation.w * imu->orientation.w + imu->orientation.x * imu->orientation.x +
                                  imu->orientation.y * imu->orientation.y + imu->orientation.z * imu->orientation.z);
    EXPECT_NEAR(norm, 1.0, 1e-12);
    EXPECT_NEAR(imu->orientation.z, std::sin(0.25), 1e-12);
    EXPECT_DOUBLE_EQ(imu->orientation_covariance[0], 1e-4);
    EXPECT_DOUBLE_EQ(imu->angular_velocity_covariance[4], 3e-6);
    EXPECT_DOUBLE_EQ(imu->linear_acceleration_covariance[8], 6e-3);
    EXPECT_DOUBLE_EQ(imu->linear_acceleration.z, 9.81);
    EXPECT_EQ(imu->header.stamp.sec, 1'700'000'000);
  }
}

TEST(DdsPublisher, MagInTeslaRawPerSensorAndAttitude) {
  DdsPublisherOptions options;
  options.domain_id = kDomain + 1;
  options.sensor_names = {"imu0", "imu1"};
  DdsPublisher publisher(options);
  dds_qos_t* qos = make_stream_reader_qos(true, 10);
  DdsReader<sensor_msgs_msg_dds__MagneticField_> mag(&sensor_msgs_msg_dds__MagneticField__desc, "rt/imu/mag", qos,
                                                     kDomain + 1);
  DdsReader<sensor_msgs_msg_dds__Imu_> raw1(&sensor_msgs_msg_dds__Imu__desc, "rt/imu1/data_raw", qos, kDomain + 1);
  DdsReader<imu_fusion_msg_Attitude> attitude(&imu_fusion_msg_Attitude_desc, "rt/imu_fusion/attitude", qos,
                                              kDomain + 1);
  dds_delete_qos(qos);
  ASSERT_TRUE(publish_until(publisher, [&] {
    const auto s = publisher.subscribers();
    return s.mag >= 1 && s.raw >= 1 && s.attitude >= 1;
  }));
  publish_until(
      publisher, [] { return false; }, 3);

  const auto* m = mag.take(2000ms);
  ASSERT_NE(m, nullptr);
  EXPECT_NEAR(m->magnetic_field.z, -44e-6, 1e-15);
  EXPECT_NEAR(m->magnetic_field_covariance[0], 0.36e-12, 1e-24);

  const auto* r = raw1.take(2000ms);
  ASSERT_NE(r, nullptr);
  EXPECT_DOUBLE_EQ(r->angular_velocity.x, 0.2);
  EXPECT_DOUBLE_EQ(r->orientation_covariance[0], -1.0);  // REP-145: no orientation in data_raw

  const auto* a = attitude.take(2000ms);
  ASSERT_NE(a, nullptr);
  EXPECT_NEAR(a->yaw_pitch_roll_deg[0], 2 * 0.25 * 180.0 / M_PI, 1e-9);
  EXPECT_NEAR(a->yaw_pitch_roll_deg[1], 0.0, 1e-9);
  EXPECT_STREQ(a->world_frame, "enu");
}

TEST(DdsPublisher, LateJoinerReceivesLatestHealth) {
  DdsPublisherOptions options;
  options.domain_id = kDomain + 2;
  options.sensor_names = {"imu0", "imu1"};
  DdsPublisher publisher(options);
  CycleRecord record = make_record(7);
  record.loop.cycles = 1234;
  record.sensors[1].state = SensorState::excluded;
  HealthInfo info;
  info.rate_hz = 100.0;
  publisher.publish_health(record, info, {{"imu0", 2, 0x68}, {"imu1", 4, 0x68}}, 1);

  // Subscribes only after the sample was written: transient-local delivers it.
  dds_qos_t* qos = make_state_qos();
  DdsReader<imu_fusion_msg_Health> health(&imu_fusion_msg_Health_desc, "rt/imu_fusion/health", qos, kDomain + 2);
  dds_delete_qos(qos);
  const auto* h = health.take(5000ms);
  ASSERT_NE(h, nullptr);
  EXPECT_EQ(h->cycles, 1234u);
  ASSERT_EQ(h->sensors._length, 2u);
  EXPECT_STREQ(h->sensors._buffer[1].state, "excluded");
  EXPECT_EQ(h->sensors._buffer[1].mux_channel, 4u);
}

}  // namespace

// A stream topic nobody reads costs nothing: no sample is built or written until a reader
// matches, writing starts when one does, and stops again when it leaves.
TEST(DdsPublisher, StreamsWithoutReadersAreSkippedUntilOneMatches) {
  DdsPublisherOptions options;
  options.domain_id = kDomain + 3;
  options.sensor_names = {"imu0", "imu1"};
  DdsPublisher publisher(options);
  for (int i = 0; i < 10; ++i) publisher.publish_cycle(make_record(static_cast<std::uint64_t>(i)), 0);
  EXPECT_EQ(publisher.stream_writes(), 0u);
  // Per cycle: imu, attitude, mag and the two sensors' data_raw (make_record has no per-sensor mag).
  EXPECT_EQ(publisher.stream_skips(), 10u * 5u);

  {
    dds_qos_t* qos = make_stream_reader_qos(true, 10);
    DdsReader<imu_fusion_msg_Attitude> attitude(&imu_fusion_msg_Attitude_desc, "rt/imu_fusion/attitude", qos,
                                                kDomain + 3);
    dds_delete_qos(qos);
    ASSERT_TRUE(publish_until(publisher, [&] { return publisher.stream_writes() >= 3; }))
        << "the attitude writer never saw its reader";
    const auto* a = attitude.take(2000ms);
    ASSERT_NE(a, nullptr);
    EXPECT_NEAR(a->yaw_pitch_roll_deg[0], 2 * 0.25 * 180.0 / M_PI, 1e-9);
    // Only the read topic is written: one write per cycle.
    const std::uint64_t writes = publisher.stream_writes();
    const std::uint64_t skips = publisher.stream_skips();
    publisher.publish_cycle(make_record(1000), 0);
    EXPECT_EQ(publisher.stream_writes(), writes + 1);
    EXPECT_EQ(publisher.stream_skips(), skips + 4);
  }
  // The reader has gone: writing stops again once the writer has noticed.
  ASSERT_TRUE(publish_until(publisher, [&] {
    const std::uint64_t writes = publisher.stream_writes();
    publisher.publish_cycle(make_record(2000), 0);
    return publisher.stream_writes() == writes;
  }));
}
