#include "daemon/dds_publisher.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>

#include "ImuFusion.h"
#include "fusion/rotation.hpp"
#include "RosSensorMsgs.h"

namespace imu::daemon {
namespace {

constexpr double kTeslaPerMicrotesla = 1e-6;

dds_entity_t make_writer(dds_entity_t participant, const dds_topic_descriptor_t* type, const std::string& name,
                         const dds_qos_t* qos) {
  const dds_entity_t topic =
      dds_check(dds_create_topic(participant, type, name.c_str(), nullptr, nullptr), "create topic " + name);
  return dds_check(dds_create_writer(participant, topic, qos, nullptr), "create writer " + name);
}

void fill_diagonal(double (&out)[9], double variance) {
  for (double& v : out) v = 0.0;
  out[0] = out[4] = out[8] = variance;
}

}  // namespace

RosTime to_ros_time(std::int64_t realtime_ns) {
  std::int64_t sec = realtime_ns / 1000000000;
  std::int64_t nsec = realtime_ns % 1000000000;
  if (nsec < 0) {
    nsec += 1000000000;
    --sec;
  }
  return {static_cast<std::int32_t>(sec), static_cast<std::uint32_t>(nsec)};
}

DdsPublisher::DdsPublisher(const DdsPublisherOptions& options) : options_(options) {
  participant_ = make_participant(options.domain_id, options.security, "the publisher");
  const TopicNames names{options.topic_prefix};
  const DdsQos stream_qos(make_stream_writer_qos());
  const DdsQos state_qos(make_state_qos());
  const dds_entity_t p = participant_.get();
  imu_ = make_stream_writer(&sensor_msgs_msg_dds__Imu__desc, names.imu(), stream_qos.get());
  if (options.publish_mag)
    mag_ = make_stream_writer(&sensor_msgs_msg_dds__MagneticField__desc, names.mag(), stream_qos.get());
  attitude_ = make_stream_writer(&imu_fusion_msg_Attitude_desc, names.attitude(), stream_qos.get());
  health_writer_ = make_writer(p, &imu_fusion_msg_Health_desc, names.health(), state_qos.get());
  calibration_writer_ = make_writer(p, &imu_fusion_msg_Calibration_desc, names.calibration(), state_qos.get());
  if (options.publish_raw) {
    for (std::size_t k = 0; k < options.sensor_names.size(); ++k)
      raw_.push_back(
          make_stream_writer(&sensor_msgs_msg_dds__Imu__desc, names.raw(static_cast<int>(k)), stream_qos.get()));
    if (options.publish_mag) {
      for (std::size_t k = 0; k < options.sensor_names.size(); ++k)
        raw_mag_.push_back(make_stream_writer(&sensor_msgs_msg_dds__MagneticField__desc,
                                              names.raw_mag(static_cast<int>(k)), stream_qos.get()));
    }
  }
  if (options.commands_enabled) commands_ = std::make_unique<DdsCommandBridge>(p, names, options.commands);
}

// The command bridge stops first; deleting the participant deletes the writers (and their
// listeners) before the StreamWriter objects the listeners point to go.
DdsPublisher::~DdsPublisher() {
  commands_.reset();
  participant_.reset();
}

std::unique_ptr<DdsPublisher::StreamWriter> DdsPublisher::make_stream_writer(const dds_topic_descriptor_t* type,
                                                                             const std::string& name,
                                                                             const dds_qos_t* qos) {
  auto w = std::make_unique<StreamWriter>();
  const dds_entity_t topic =
      dds_check(dds_create_topic(participant_.get(), type, name.c_str(), nullptr, nullptr), "create topic " + name);
  dds_listener_t* listener = dds_create_listener(w.get());
  dds_lset_publication_matched(listener, [](dds_entity_t, const dds_publication_matched_status_t status, void* arg) {
    static_cast<StreamWriter*>(arg)->readers.store(status.current_count, std::memory_order_relaxed);
  });
  const dds_entity_t writer = dds_create_writer(participant_.get(), topic, qos, listener);
  dds_delete_listener(listener);  // the writer keeps a copy
  w->handle = dds_check(writer, "create writer " + name);
  return w;
}

bool DdsPublisher::wanted(const std::unique_ptr<StreamWriter>& w) {
  if (!w) return false;
  if (w->readers.load(std::memory_order_relaxed) > 0) {
    ++stream_writes_;
    return true;
  }
  ++stream_skips_;
  return false;
}

void DdsPublisher::write(dds_entity_t writer, const void* sample) {
  if (writer <= 0) return;
  if (dds_write(writer, sample) < 0) ++write_errors_;
}

void DdsPublisher::publish_cycle(const CycleRecord& r, std::int64_t realtime_ns) {
  const RosTime stamp = to_ros_time(realtime_ns);
  char* frame_id = const_cast<char*>(options_.frame_id.c_str());
  std_msgs_msg_dds__Header_ header{};
  header.stamp.sec = stamp.sec;
  header.stamp.nanosec = stamp.nanosec;
  header.frame_id = frame_id;

  if (wanted(imu_)) {
    sensor_msgs_msg_dds__Imu_ imu{};
    imu.header = header;
    imu.orientation.w = r.q_world_from_board[0];
    imu.orientation.x = r.q_world_from_board[1];
    imu.orientation.y = r.q_world_from_board[2];
    imu.orientation.z = r.q_world_from_board[3];
    if (r.initialised) {
      std::memcpy(imu.orientation_covariance, r.attitude_cov_rad2, sizeof imu.orientation_covariance);
    } else {
      imu.orientation_covariance[0] = -1.0;  // REP-145: orientation not (yet) known
    }
    imu.angular_velocity = {r.angular_velocity_radps[0], r.angular_velocity_radps[1], r.angular_velocity_radps[2]};
    fill_diagonal(imu.angular_velocity_covariance, r.gyro_noise_var_radps2);
    imu.linear_acceleration = {r.accel_mps2[0], r.accel_mps2[1], r.accel_mps2[2]};
    fill_diagonal(imu.linear_acceleration_covariance, r.accel_noise_var_mps2sq);
    write(imu_->handle, &imu);
  }

  if (wanted(attitude_)) {
    imu_fusion_msg_Attitude att{};
    att.stamp_monotonic_ns = static_cast<std::int64_t>(r.t_s * 1e9);
    att.stamp_realtime_ns = realtime_ns;
    att.cycle = r.cycle;
    att.frame_id = frame_id;
    att.world_frame = const_cast<char*>(options_.world_frame.c_str());
    std::memcpy(att.q_world_from_board, r.q_world_from_board, sizeof att.q_world_from_board);
    const fusion::YawPitchRoll ypr = fusion::yaw_pitch_roll_from(fusion::Quat(
        r.q_world_from_board[0], r.q_world_from_board[1], r.q_world_from_board[2], r.q_world_from_board[3]));
    att.yaw_pitch_roll_deg[0] = fusion::rad_to_deg(ypr.yaw_rad);
    att.yaw_pitch_roll_deg[1] = fusion::rad_to_deg(ypr.pitch_rad);
    att.yaw_pitch_roll_deg[2] = fusion::rad_to_deg(ypr.roll_rad);
    std::memcpy(att.attitude_covariance_rad2, r.attitude_cov_rad2, sizeof att.attitude_covariance_rad2);
    std::memcpy(att.angular_velocity_radps, r.angular_velocity_radps, sizeof att.angular_velocity_radps);
    std::memcpy(att.gyro_bias_radps, r.gyro_bias_radps, sizeof att.gyro_bias_radps);
    att.flags = r.flags;
    att.reset_counter = r.reset_counter;
    att.sensors_used_mask = r.sensors_used_mask;
    write(attitude_->handle, &att);
  }

  if (r.has_field && wanted(mag_)) {
    sensor_msgs_msg_dds__MagneticField_ mag{};
    mag.header = header;
    mag.magnetic_field = {r.field_uT[0] * kTeslaPerMicrotesla, r.field_uT[1] * kTeslaPerMicrotesla,
                          r.field_uT[2] * kTeslaPerMicrotesla};
    fill_diagonal(mag.magnetic_field_covariance, r.field_noise_var_uT2 * kTeslaPerMicrotesla * kTeslaPerMicrotesla);
    write(mag_->handle, &mag);
  }

  // Per-sensor noise: the combined variance times the number of sensors fused.
  const double fused = std::max(1, __builtin_popcount(r.sensors_used_mask));
  for (std::size_t k = 0; k < raw_.size() && k < static_cast<std::size_t>(r.sensor_count); ++k) {
    const SensorCycleData& s = r.sensors[k];
    if ((!s.has_gyro && !s.has_accel) || !wanted(raw_[k])) continue;
    sensor_msgs_msg_dds__Imu_ raw{};
    raw.header = header;
    raw.orientation.w = 1.0;
    raw.orientation_covariance[0] = -1.0;  // REP-145: data_raw carries no orientation
    raw.angular_velocity = {s.gyro_radps[0], s.gyro_radps[1], s.gyro_radps[2]};
    raw.linear_acceleration = {s.accel_mps2[0], s.accel_mps2[1], s.accel_mps2[2]};
    fill_diagonal(raw.angular_velocity_covariance, r.gyro_noise_var_radps2 * fused);
    fill_diagonal(raw.linear_acceleration_covariance, r.accel_noise_var_mps2sq * fused);
    write(raw_[k]->handle, &raw);
  }
  // Only when the AK8963 delivered a new measurement this cycle (it runs at 100 Hz at most).
  for (std::size_t k = 0; k < raw_mag_.size() && k < static_cast<std::size_t>(r.sensor_count); ++k) {
    const SensorCycleData& s = r.sensors[k];
    if (!s.has_mag || !wanted(raw_mag_[k])) continue;
    sensor_msgs_msg_dds__MagneticField_ field{};
    field.header = header;
    field.magnetic_field = {s.field_uT[0] * kTeslaPerMicrotesla, s.field_uT[1] * kTeslaPerMicrotesla,
                            s.field_uT[2] * kTeslaPerMicrotesla};
    fill_diagonal(field.magnetic_field_covariance,
                  r.field_noise_var_uT2 * fused * kTeslaPerMicrotesla * kTeslaPerMicrotesla);
    write(raw_mag_[k]->handle, &field);
  }
}

void DdsPublisher::publish_health(const CycleRecord& latest, const HealthInfo& info,
                                  const std::vector<SensorHealthInfo>& sensors, std::int64_t realtime_ns) {
  std::vector<imu_fusion_msg_SensorHealth> items(sensors.size());
  for (std::size_t k = 0; k < sensors.size(); ++k) {
    const SensorCycleData& s = latest.sensors[k];
    imu_fusion_msg_SensorHealth& h = items[k];
    h.name = const_cast<char*>(sensors[k].name.c_str());
    h.state = const_cast<char*>(to_string(s.state));
    h.mux_channel = sensors[k].mux_channel;
    h.address = sensors[k].address;
    h.samples = s.samples;
    h.read_errors = s.read_errors;
    h.mag_overflows = s.mag_overflows;
    h.rejections = s.rejections;
    std::memcpy(h.gyro_bias_radps, s.gyro_bias_radps, sizeof h.gyro_bias_radps);
    h.temperature_degC = s.temperature_degC;
  }
  imu_fusion_msg_Health health{};
  health.stamp_realtime_ns = realtime_ns;
  health.state = const_cast<char*>(info.state.c_str());
  health.rate_hz = info.rate_hz;
  health.period_jitter_p99_us = info.period_jitter_p99_us;
  health.period_jitter_max_us = info.period_jitter_max_us;
  health.overruns = latest.loop.overruns;
  health.cycles = latest.loop.cycles;
  health.bus_time_per_cycle_us = info.bus_time_per_cycle_us;
  health.samples_dropped = latest.loop.queue_drops;
  health.calibration_state = const_cast<char*>(info.calibration_state.c_str());
  health.sensors._length = static_cast<std::uint32_t>(items.size());
  health.sensors._maximum = static_cast<std::uint32_t>(items.size());
  health.sensors._buffer = items.data();
  health.sensors._release = false;
  write(health_writer_, &health);
}

void DdsPublisher::publish_calibration(const CalibrationInfo& info, std::int64_t realtime_ns) {
  std::vector<imu_fusion_msg_SensorCalibration> items(info.sensors.size());
  for (std::size_t k = 0; k < items.size(); ++k) {
    const CalibrationInfo::Sensor& s = info.sensors[k];
    imu_fusion_msg_SensorCalibration& c = items[k];
    c.name = const_cast<char*>(s.name.c_str());
    c.key = const_cast<char*>(s.key.c_str());
    std::memcpy(c.gyro_bias_radps, s.gyro_bias_radps, sizeof c.gyro_bias_radps);
    std::memcpy(c.accel_bias_mps2, s.accel_bias_mps2, sizeof c.accel_bias_mps2);
    std::memcpy(c.accel_correction, s.accel_correction, sizeof c.accel_correction);
    std::memcpy(c.hard_iron_uT, s.hard_iron_uT, sizeof c.hard_iron_uT);
    std::memcpy(c.soft_iron, s.soft_iron, sizeof c.soft_iron);
    c.mag_residual_uT = s.mag_residual_uT;
  }
  imu_fusion_msg_Calibration cal{};
  cal.stamp_realtime_ns = realtime_ns;
  cal.source = const_cast<char*>(info.source.c_str());
  cal.sensors._length = static_cast<std::uint32_t>(items.size());
  cal.sensors._maximum = static_cast<std::uint32_t>(items.size());
  cal.sensors._buffer = items.data();
  cal.sensors._release = false;
  write(calibration_writer_, &cal);
}

DdsPublisher::Subscribers DdsPublisher::subscribers() const {
  auto matched = [](dds_entity_t writer) -> std::uint32_t {
    if (writer <= 0) return 0;
    dds_publication_matched_status_t status{};
    if (dds_get_publication_matched_status(writer, &status) < 0) return 0;
    return status.current_count;
  };
  auto stream = [&](const std::unique_ptr<StreamWriter>& w) -> std::uint32_t { return w ? matched(w->handle) : 0; };
  Subscribers s;
  s.imu = stream(imu_);
  s.mag = stream(mag_);
  s.attitude = stream(attitude_);
  s.health = matched(health_writer_);
  s.calibration = matched(calibration_writer_);
  for (const auto& w : raw_) s.raw += stream(w);
  for (const auto& w : raw_mag_) s.raw += stream(w);
  return s;
}

}  // namespace imu::daemon
