#include "daemon/dds_entities.hpp"

#include <memory>
#include <mutex>
#include <stdexcept>
#include <vector>

#include "daemon/dds_security.hpp"

namespace imu::daemon {
namespace {

// Cyclone says why it refused a participant (which certificate, which check) only in its
// log; while one is created, error and warning lines are collected to put in the exception.
// The sink is process-wide, so creations are serialised.
std::mutex g_creation_mutex;

struct LogCapture {
  std::vector<std::string> lines;
  static void sink(void* self, const dds_log_data_t* data) {
    if (data == nullptr || data->message == nullptr) return;
    if ((data->priority & (DDS_LC_FATAL | DDS_LC_ERROR | DDS_LC_WARNING)) == 0) return;
    auto* capture = static_cast<LogCapture*>(self);
    if (capture->lines.size() >= 8) return;
    std::string line(data->message, data->size);
    while (!line.empty() && (line.back() == '\n' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) capture->lines.push_back(std::move(line));
  }
};

dds_qos_t* make_qos(dds_reliability_kind_t reliability, dds_duration_t max_blocking, dds_durability_kind_t durability,
                    int32_t keep_last) {
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, reliability, max_blocking);
  dds_qset_durability(qos, durability);
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, keep_last);
  return qos;
}

}  // namespace

DdsEntity make_participant(int domain_id, const DdsSecurityConfig& security, const std::string& who) {
  const DdsQos qos(dds_create_qos());
  apply_dds_security(qos.get(), security);
  const std::lock_guard<std::mutex> lock(g_creation_mutex);
  LogCapture capture;
  dds_set_log_sink(&LogCapture::sink, &capture);
  const dds_entity_t participant = dds_create_participant(static_cast<dds_domainid_t>(domain_id), qos.get(), nullptr);
  dds_set_log_sink(nullptr, nullptr);  // back to Cyclone's default sink
  if (participant < 0) {
    std::string text = "DDS: create participant for " + who + " (domain " + std::to_string(domain_id) +
                       (security.enabled ? ", DDS Security on" : "") + "): " + dds_strretcode(participant);
    for (const std::string& line : capture.lines) text += "; " + line;
    if (security.enabled && capture.lines.empty())
      text +=
          "; check dds.security (certificates signed by identity_ca, key matching identity_certificate, "
          "governance/permissions signed by permissions_ca)";
    throw std::runtime_error(text);
  }
  return DdsEntity(participant);
}

dds_return_t dds_check(dds_return_t rc, const std::string& what) {
  if (rc < 0) throw std::runtime_error("DDS: " + what + ": " + dds_strretcode(rc));
  return rc;
}

dds_qos_t* make_stream_writer_qos() {
  return make_qos(DDS_RELIABILITY_RELIABLE, DDS_MSECS(5), DDS_DURABILITY_VOLATILE, 10);
}

dds_qos_t* make_state_qos() {
  return make_qos(DDS_RELIABILITY_RELIABLE, DDS_MSECS(100), DDS_DURABILITY_TRANSIENT_LOCAL, 1);
}

dds_qos_t* make_command_qos() {
  return make_qos(DDS_RELIABILITY_RELIABLE, DDS_MSECS(100), DDS_DURABILITY_VOLATILE, 16);
}

dds_qos_t* make_stream_reader_qos(bool reliable, int depth) {
  return make_qos(reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT, DDS_MSECS(100),
                  DDS_DURABILITY_VOLATILE, depth);
}

}  // namespace imu::daemon
