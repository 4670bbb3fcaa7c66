// A typed DDS reader with a bounded wait, for imuctl and the tests (not used by the daemon's
// real-time path). Samples are copied out by the generated type's own sample management.
#pragma once

#include <dds/dds.h>

#include <chrono>
#include <optional>
#include <string>

#include "daemon/dds_entities.hpp"

namespace imu::daemon {

template <typename T>
class DdsReader {
 public:
  // Creates its own participant on `domain_id` (CYCLONEDDS_URI applies; without security)
  // unless `participant` is given — make one with make_participant() to apply dds.security.
  DdsReader(const dds_topic_descriptor_t* type, const std::string& topic_name, const dds_qos_t* qos, int domain_id,
            dds_entity_t participant = 0)
      : type_(type) {
    if (participant <= 0) {
      own_participant_ = make_participant(domain_id, DdsSecurityConfig{}, "reader of " + topic_name);
      participant = own_participant_.get();
    }
    const dds_entity_t topic = dds_check(dds_create_topic(participant, type, topic_name.c_str(), nullptr, nullptr),
                                         "create topic " + topic_name);
    reader_ = dds_check(dds_create_reader(participant, topic, qos, nullptr), "create reader " + topic_name);
    waitset_ = dds_check(dds_create_waitset(participant), "create waitset");
    const dds_entity_t condition = dds_check(dds_create_readcondition(reader_, DDS_ANY_STATE), "create read condition");
    dds_check(dds_waitset_attach(waitset_, condition, reader_), "attach read condition");
  }
  ~DdsReader() { release(); }  // the participant's deletion frees the entities
  DdsReader(const DdsReader&) = delete;
  DdsReader& operator=(const DdsReader&) = delete;

  // Waits up to `timeout` for a sample; takes and returns the oldest one. The returned
  // object owns its strings/sequences until the next take or destruction.
  const T* take(std::chrono::milliseconds timeout) {
    release();
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (int attempts = 0; attempts < 1000000; ++attempts) {
      void* samples[1] = {nullptr};
      dds_sample_info_t info[1];
      const dds_return_t n = dds_take(reader_, samples, info, 1, 1);
      if (n > 0) {
        loaned_ = samples[0];
        if (info[0].valid_data) return static_cast<const T*>(loaned_);
        release();
        continue;
      }
      const auto now = std::chrono::steady_clock::now();
      if (now >= deadline) return nullptr;
      const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - now);
      dds_waitset_wait(waitset_, nullptr, 0, static_cast<dds_duration_t>(left.count()));
    }
    return nullptr;
  }

  std::uint32_t matched_writers() const {
    dds_subscription_matched_status_t status{};
    if (dds_get_subscription_matched_status(reader_, &status) < 0) return 0;
    return status.current_count;
  }
  dds_entity_t handle() const { return reader_; }

 private:
  void release() {
    if (loaned_ != nullptr) {
      void* samples[1] = {loaned_};
      dds_return_loan(reader_, samples, 1);
      loaned_ = nullptr;
    }
  }

  const dds_topic_descriptor_t* type_;
  DdsEntity own_participant_;
  dds_entity_t reader_ = 0;
  dds_entity_t waitset_ = 0;
  void* loaned_ = nullptr;
};

}  // namespace imu::daemon
