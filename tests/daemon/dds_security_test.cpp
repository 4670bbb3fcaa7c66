// DDS Security and commands over DDS, end to end: a throw-away PKI made at run time
// (tests/daemon/make_test_pki.sh: identity CA, permissions CA, daemon and operator identities,
// an intruder signed by a different CA), the real imu-fusiond on the simulated board with
// dds.security and dds.commands on, and three participants: the operator (receives, commands),
// the intruder (wrong CA) and one without security — the last two must get nothing and change
// nothing. Also the config validation of the new keys. DDS domains 170-179; every wait bounded.
#include <sys/wait.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "ImuFusion.h"
#include "RosSensorMsgs.h"
#include "daemon/config.hpp"
#include "daemon/control_server.hpp"
#include "daemon/dds_command_bridge.hpp"
#include "daemon/dds_entities.hpp"
#include "daemon/dds_reader.hpp"
#include "daemon/dds_security.hpp"
#include "tests/support/child_entry.hpp"
#include "tests/support/daemon_process.hpp"
#include "tests/support/fusiond_process.hpp"

namespace {

using namespace std::chrono_literals;
using imu::daemon::ConfigError;
using imu::daemon::DdsEntity;
using imu::daemon::DdsSecurityConfig;
using imu::test::source_dir;
using imu::test::TempDir;
using imu::test::write_text;
using nlohmann::json;
namespace fs = std::filesystem;

// The files of a PKI made by make_test_pki.sh in `dir`.
class PkiFiles {
 public:
  explicit PkiFiles(std::string dir) : dir_(std::move(dir)) {}
  const std::string& dir() const { return dir_; }
  std::string file(const std::string& name) const { return dir_ + "/" + name; }
  // The settings of one identity ("daemon", "operator": the trusted world; "intruder": its own
  // CA, its own signed documents).
  DdsSecurityConfig identity(const std::string& who) const {
    DdsSecurityConfig s;
    s.enabled = true;
    const bool rogue = who == "intruder";
    s.identity_ca = file(rogue ? "rogue_ca.pem" : "identity_ca.pem");
    s.identity_certificate = file(who + ".pem");
    s.private_key = file(who + "_key.pem");
    s.permissions_ca = file(rogue ? "rogue_ca.pem" : "permissions_ca.pem");
    s.governance = file(rogue ? "intruder_governance.p7s" : "governance.p7s");
    s.permissions = file(rogue ? "intruder_permissions.p7s" : "permissions.p7s");
    return s;
  }
  // --set assignments giving the daemon its identity.
  std::vector<std::string> daemon_sets() const {
    const DdsSecurityConfig s = identity("daemon");
    return {"dds.security.enabled=true",
            "dds.security.identity_ca=\"" + s.identity_ca + "\"",
            "dds.security.identity_certificate=\"" + s.identity_certificate + "\"",
            "dds.security.private_key=\"" + s.private_key + "\"",
            "dds.security.permissions_ca=\"" + s.permissions_ca + "\"",
            "dds.security.governance=\"" + s.governance + "\"",
            "dds.security.permissions=\"" + s.permissions + "\""};
  }

 private:
  std::string dir_;
};

// One PKI for the whole file (key generation is the slow part), made at run time.
struct Pki {
  TempDir temp{"imu-dds-pki"};
  PkiFiles files{temp.path().string()};
  Pki() {
    const std::string cmd = "sh '" + source_dir() + "/tests/daemon/make_test_pki.sh' '" + files.dir() + "'";
    const int rc = std::system(cmd.c_str());
    if (rc != 0) throw std::runtime_error("make_test_pki.sh failed (" + std::to_string(rc) + "): " + cmd);
  }
};

const PkiFiles& pki() {
  static const Pki instance;
  return instance.files;
}

// imu-fusiond on the simulated board (config/sim.yaml) with its control socket.
using Daemon = imu::test::FusiondProcess;

// The filter's reset counter as the control socket reports it: reset_filter raises it.
std::uint64_t reset_counter(Daemon& daemon) {
  const json s = daemon.request({{"cmd", "status"}});
  return s.at("result").at("filter").at("reset_counter").get<std::uint64_t>();
}

struct QosFree {
  void operator()(dds_qos_t* q) const { dds_delete_qos(q); }
};
using QosPtr = std::unique_ptr<dds_qos_t, QosFree>;

// One participant as a client of the daemon: reads rt/imu/data and the command replies,
// writes command requests.
class Client {
 public:
  Client(int domain, const DdsSecurityConfig& security, const std::string& who)
      : participant_(imu::daemon::make_participant(domain, security, who)) {
    const imu::daemon::TopicNames names{"rt/"};
    const QosPtr stream(imu::daemon::make_stream_reader_qos(true, 10));
    const QosPtr command(imu::daemon::make_command_qos());
    imu_ = std::make_unique<imu::daemon::DdsReader<sensor_msgs_msg_dds__Imu_>>(
        &sensor_msgs_msg_dds__Imu__desc, names.imu(), stream.get(), domain, participant_.get());
    replies_ = std::make_unique<imu::daemon::DdsReader<imu_fusion_msg_CommandReply>>(
        &imu_fusion_msg_CommandReply_desc, names.command_reply(), command.get(), domain, participant_.get());
    const dds_entity_t topic =
        imu::daemon::dds_check(dds_create_topic(participant_.get(), &imu_fusion_msg_CommandRequest_desc,
                                                names.command().c_str(), nullptr, nullptr),
                               "create command topic");
    writer_ = imu::daemon::dds_check(dds_create_writer(participant_.get(), topic, command.get(), nullptr),
                                     "create command writer");
  }

  // Samples of rt/imu/data taken within `window`.
  int count_imu(std::chrono::milliseconds window) {
    int n = 0;
    const auto deadline = std::chrono::steady_clock::now() + window;
    for (int i = 0; i < 100000 && std::chrono::steady_clock::now() < deadline; ++i)
      if (imu_->take(50ms) != nullptr) ++n;
    return n;
  }
  // Whether a first rt/imu/data sample arrives within `limit`.
  bool first_imu(std::chrono::seconds limit) { return imu_->take(limit) != nullptr; }
  // Both halves of the command path matched: the command writer to the daemon's reader and the
  // reply reader to the daemon's reply writer. Under load the second secured match can come
  // later than the first, and a reply written before it is lost (the reply topic is volatile).
  bool wait_command_path(std::chrono::seconds limit) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < deadline) {
      if (command_readers() > 0 && replies_->matched_writers() > 0) return true;
      std::this_thread::sleep_for(50ms);
    }
    return false;
  }
  std::uint32_t command_readers() const {
    dds_publication_matched_status_t status{};
    dds_get_publication_matched_status(writer_, &status);
    return status.current_count;
  }
  void send(const std::string& id, const std::string& command, const std::string& arguments = "") {
    imu_fusion_msg_CommandRequest r{};
    r.request_id = const_cast<char*>(id.c_str());
    r.command = const_cast<char*>(command.c_str());
    r.arguments_json = const_cast<char*>(arguments.c_str());
    EXPECT_EQ(dds_write(writer_, &r), DDS_RETCODE_OK);
  }
  // The reply to `id` (parsed reply_json), or null when none arrives in `limit`.
  json reply(const std::string& id, std::chrono::milliseconds limit) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    for (int i = 0; i < 1000 && std::chrono::steady_clock::now() < deadline; ++i) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      const imu_fusion_msg_CommandReply* r = replies_->take(std::max(left, 1ms));
      if (r == nullptr) break;
      ++replies_seen;
      if (r->request_id != nullptr && id == r->request_id) return json::parse(r->reply_json ? r->reply_json : "null");
    }
    return nullptr;
  }
  int replies_seen = 0;

 private:
  DdsEntity participant_;
  std::unique_ptr<imu::daemon::DdsReader<sensor_msgs_msg_dds__Imu_>> imu_;
  std::unique_ptr<imu::daemon::DdsReader<imu_fusion_msg_CommandReply>> replies_;
  dds_entity_t writer_ = 0;
};

// ---- outsiders, each in a process of its own ------------------------------------------------------
//
// Cyclone loads security per domain and process: a participant without security cannot join a
// domain where this process already has a secured one. So each outsider runs in a child: this
// test executable again, as its child entry dds_outsider with its role in the environment.

constexpr int kSecuredDomain = 171;
constexpr auto kOutsiderWindow = 5s;

// The outsider's side: sends reset_filter three times, counts what arrives for the window and
// writes {"imu": N, "reply": ..., "replies": N, "command_readers": N} (or {"error": ...}) to
// the result file. Role "operator" is the control: the same harness with the right identity
// must see data and get a reply.
IMU_TEST_CHILD_ENTRY(dds_outsider) {
  const char* role = std::getenv("IMU_DDS_OUTSIDER");
  if (role == nullptr) return 2;
  const PkiFiles keys(std::getenv("IMU_DDS_OUTSIDER_PKI"));
  const std::string out = std::getenv("IMU_DDS_OUTSIDER_OUT");
  json result;
  try {
    const std::string who = role;
    const DdsSecurityConfig security = who == "plain" ? DdsSecurityConfig{} : keys.identity(who);
    Client client(kSecuredDomain, security, who);
    // The control child (the operator's identity) asks for status only, so that the reset
    // counter stays what the outsiders could have changed.
    if (who == "operator") {
      // The control. Its side can see both halves of the command path matched before the
      // daemon's side has matched its reply reader, and a volatile reply written before that is
      // lost (seen in CI under load): status is idempotent, so it asks again under the same id,
      // every 500 ms and at most 10 times, until one is answered (a late answer still counts).
      client.wait_command_path(15s);
      json reply;
      for (int i = 0; i < 10 && reply.is_null(); ++i) {
        client.send(who + "-0", "status");
        reply = client.reply(who + "-0", 500ms);
      }
      result["imu"] = client.count_imu(kOutsiderWindow);
      result["reply"] = reply;
    } else {
      for (int i = 0; i < 3; ++i) client.send(who + "-" + std::to_string(i), "reset_filter");
      result["imu"] = client.count_imu(kOutsiderWindow);
      result["reply"] = client.reply(std::string(role) + "-0", 1s);
    }
    result["replies"] = client.replies_seen;
    result["command_readers"] = client.command_readers();
  } catch (const std::exception& e) {
    result["error"] = e.what();
  }
  write_text(out, result.dump());
  return 0;
}

class Outsider {
 public:
  Outsider(const TempDir& dir, const std::string& role)
      : out_(dir.file(role + ".json")),
        process_({"/proc/self/exe"},
                 {"IMU_TEST_CHILD=dds_outsider", "IMU_DDS_OUTSIDER=" + role, "IMU_DDS_OUTSIDER_PKI=" + pki().dir(),
                  "IMU_DDS_OUTSIDER_OUT=" + out_},
                 dir.file(role + ".log")) {}
  // Its result, once it has ended (bounded).
  json result() {
    if (!process_.wait_exit(30s)) return {{"error", "did not finish"}};
    try {
      return json::parse(imu::test::read_text(out_));
    } catch (const std::exception& e) {
      return {{"error", std::string("no result: ") + e.what() + "\n" + process_.log()}};
    }
  }

 private:
  std::string out_;
  imu::test::ChildProcess process_;
};

// ---- the secured daemon --------------------------------------------------------------------------

TEST(DdsSecurity, OnlyTheCertifiedOperatorReadsAndCommands) {
  const PkiFiles& keys = pki();
  TempDir dir("imu-dds-security");
  std::vector<std::string> sets = keys.daemon_sets();
  sets.push_back("dds.commands.enabled=true");
  sets.push_back("dds.commands.allow=[status, reset_filter]");
  Daemon daemon(dir, kSecuredDomain, sets);
  ASSERT_TRUE(daemon.wait_ready(25s)) << daemon.log();
  EXPECT_NE(daemon.log().find("DDS Security on"), std::string::npos) << daemon.log();

  Client op(kSecuredDomain, keys.identity("operator"), "operator");

  // The operator: authenticated, allowed to subscribe, gets the data (decrypted).
  ASSERT_TRUE(op.first_imu(20s)) << "the operator received no rt/imu/data\n" << daemon.log();
  ASSERT_TRUE(op.wait_command_path(15s))
      << "the operator's command writer and reply reader never both matched the daemon";

  // An allowed command runs (through the control server) and has its effect.
  const std::uint64_t resets_before = reset_counter(daemon);
  op.send("op-1", "reset_filter");
  const json r1 = op.reply("op-1", 10s);
  ASSERT_TRUE(r1.is_object()) << "no reply to reset_filter\n" << daemon.log();
  EXPECT_TRUE(r1.value("ok", false)) << r1.dump();
  EXPECT_EQ(r1.value("id", json()), "op-1");
  std::uint64_t resets_after = resets_before;
  for (int i = 0; i < 50 && resets_after == resets_before; ++i) {
    std::this_thread::sleep_for(100ms);
    resets_after = reset_counter(daemon);
  }
  EXPECT_GT(resets_after, resets_before) << "reset_filter over DDS did not reset the filter";

  // status is allowed and answers with the daemon's state; reload is not on the list.
  op.send("op-2", "status");
  const json r2 = op.reply("op-2", 10s);
  ASSERT_TRUE(r2.is_object());
  EXPECT_TRUE(r2.value("ok", false)) << r2.dump();
  EXPECT_TRUE(r2["result"].contains("filter")) << r2.dump();
  op.send("op-3", "reload");
  const json r3 = op.reply("op-3", 10s);
  ASSERT_TRUE(r3.is_object());
  EXPECT_FALSE(r3.value("ok", true));
  EXPECT_EQ(r3["error"].value("code", ""), "not_allowed") << r3.dump();

  // The intruder (identity from another CA, claiming the operator's name) and a participant
  // without security: nothing while the operator keeps receiving, and their reset_filter
  // requests reach no reader, get no reply and change nothing.
  const std::uint64_t resets_mid = reset_counter(daemon);
  Outsider intruder(dir, "intruder");
  Outsider plain(dir, "plain");
  Outsider control(dir, "operator");
  const int operator_samples = op.count_imu(kOutsiderWindow);
  EXPECT_GT(operator_samples, 50) << "the operator stopped receiving during the window";
  const json c = control.result();
  ASSERT_FALSE(c.contains("error")) << c.dump();
  EXPECT_GT(c.value("imu", 0), 0) << "the harness itself receives nothing: " << c.dump();
  EXPECT_TRUE(c["reply"].is_object() && c["reply"].value("ok", false)) << c.dump();
  for (auto* outsider : {&intruder, &plain}) {
    const json r = outsider->result();
    ASSERT_FALSE(r.contains("error")) << r.dump();
    EXPECT_EQ(r.value("imu", -1), 0) << r.dump();
    EXPECT_TRUE(r["reply"].is_null()) << r.dump();
    EXPECT_EQ(r.value("replies", -1), 0) << r.dump();
    EXPECT_EQ(r.value("command_readers", -1), 0) << r.dump();
  }
  EXPECT_EQ(reset_counter(daemon), resets_mid) << "a request from outside the PKI reset the filter";
}

// ---- commands off (the default): no reader at all ----------------------------------------------

TEST(DdsCommands, DisabledMeansNoReaderNoReplyNoEffect) {
  TempDir dir("imu-dds-commands-off");
  Daemon daemon(dir, 172, {});
  ASSERT_TRUE(daemon.wait_ready(25s)) << daemon.log();
  Client plain(172, DdsSecurityConfig{}, "client");
  // Discovery works (the daemon's data arrives), so a command reader would have matched by now.
  ASSERT_TRUE(plain.first_imu(15s)) << daemon.log();
  const std::uint64_t resets = reset_counter(daemon);
  plain.send("x-1", "reset_filter");
  EXPECT_TRUE(plain.reply("x-1", 3s).is_null());
  EXPECT_EQ(plain.command_readers(), 0u) << "a command reader exists although dds.commands.enabled is false";
  EXPECT_EQ(reset_counter(daemon), resets);
}

// ---- the bridge's own rules ---------------------------------------------------------------------

TEST(DdsCommands, BridgeRunsOnlyAllowedWellFormedRequests) {
  std::vector<json> executed;
  imu::daemon::DdsCommandBridgeOptions options;
  options.allow = {"status", "calibrate"};
  options.execute = [&](const json& request) {
    executed.push_back(request);
    return json{{"v", 1}, {"id", request["id"]}, {"ok", true}, {"result", json::object()}};
  };
  const DdsEntity participant = imu::daemon::make_participant(174, DdsSecurityConfig{}, "bridge test");
  imu::daemon::DdsCommandBridge bridge(participant.get(), imu::daemon::TopicNames{"rt/"}, options);

  json r = bridge.reply_to("a", "reload", "");
  EXPECT_EQ(r["error"].value("code", ""), "not_allowed") << r.dump();
  EXPECT_NE(r["error"].value("message", "").find("status, calibrate"), std::string::npos) << r.dump();
  r = bridge.reply_to("b", "calibrate", "[1, 2]");
  EXPECT_EQ(r["error"].value("code", ""), "bad_request") << r.dump();
  r = bridge.reply_to("c", "calibrate", "{not json");
  EXPECT_EQ(r["error"].value("code", ""), "bad_request") << r.dump();
  EXPECT_TRUE(executed.empty());
  EXPECT_EQ(bridge.refused(), 3u);

  // Arguments pass through, but cannot replace the command, id or version.
  r = bridge.reply_to("d", "calibrate", R"({"action": "start", "cmd": "reload", "id": "x", "v": 9})");
  EXPECT_TRUE(r.value("ok", false)) << r.dump();
  ASSERT_EQ(executed.size(), 1u);
  EXPECT_EQ(executed[0]["cmd"], "calibrate");
  EXPECT_EQ(executed[0]["id"], "d");
  EXPECT_EQ(executed[0]["v"], 1);
  EXPECT_EQ(executed[0]["action"], "start");

  // The control server not running: an error reply, not an exception.
  options.execute = [](const json&) -> json { throw imu::daemon::ControlUnavailable{"no socket"}; };
  imu::daemon::DdsCommandBridge down(participant.get(), imu::daemon::TopicNames{"other/"}, options);
  r = down.reply_to("e", "status", "");
  EXPECT_EQ(r["error"].value("code", ""), "unavailable") << r.dump();
  EXPECT_EQ(r.value("id", json()), "e");

  // The control socket's limits hold on DDS too: size, then rate (the window is one second,
  // so a burst of 50 in a row sees at most 20 through).
  options.execute = [](const json& request) {
    return json{{"v", 1}, {"id", request["id"]}, {"ok", true}, {"result", json::object()}};
  };
  options.max_request_bytes = 64;
  imu::daemon::DdsCommandBridge limited(participant.get(), imu::daemon::TopicNames{"limited/"}, options);
  r = limited.reply_to("f", "status", R"({"pad": ")" + std::string(100, 'x') + R"("})");
  EXPECT_EQ(r["error"].value("code", ""), "too_large") << r.dump();
  int ok = 0, rate_limited = 0;
  for (int i = 0; i < 50; ++i) {
    const json reply = limited.reply_to("g" + std::to_string(i), "status", "");
    if (reply.value("ok", false)) ++ok;
    if (reply.contains("error") && reply["error"].value("code", "") == "rate_limited") ++rate_limited;
  }
  EXPECT_LE(ok, 20);
  EXPECT_GE(rate_limited, 30);
  EXPECT_EQ(ok + rate_limited, 50);
}

// ---- participant creation names the cause --------------------------------------------------------

TEST(DdsSecurity, ParticipantRefusalNamesTheCause) {
  const PkiFiles& keys = pki();
  DdsSecurityConfig s = keys.identity("operator");
  s.identity_certificate = keys.file("intruder.pem");  // signed by the rogue CA, not identity_ca
  s.private_key = keys.file("intruder_key.pem");
  try {
    const DdsEntity p = imu::daemon::make_participant(173, s, "operator");
    FAIL() << "a participant was created with a certificate its identity CA did not sign";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("create participant for operator (domain 173, DDS Security on)"), std::string::npos) << what;
    EXPECT_GT(what.find(';'), 0u) << "no explanation after the return code: " << what;
  }
  s = keys.identity("operator");
  s.plugin_directory = "/nonexistent";
  try {
    const DdsEntity p = imu::daemon::make_participant(173, s, "operator");
    FAIL() << "created without plugins";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/libdds_security_auth.so does not exist"), std::string::npos)
        << e.what();
  }
}

TEST(DdsSecurity, PluginDirectoryIsFoundNextToLibddsc) {
  const std::string dir = imu::daemon::default_security_plugin_directory();
  ASSERT_FALSE(dir.empty());
  EXPECT_TRUE(fs::exists(fs::path(dir) / "libdds_security_auth.so")) << dir;
  EXPECT_TRUE(fs::exists(fs::path(dir) / "libdds_security_crypto.so")) << dir;
}

// ---- config validation -------------------------------------------------------------------------

std::string security_yaml(const std::vector<std::string>& lines) {
  std::string y = "board:\n  kind: simulated\n  sensors:\n    - name: a\ndds:\n  security:\n    enabled: true\n";
  for (const std::string& l : lines) y += "    " + l + "\n";
  return y;
}

const std::vector<std::string> kAllFiles = {"identity_ca: identity_ca.pem", "identity_certificate: daemon.pem",
                                            "private_key: daemon_key.pem",  "permissions_ca: permissions_ca.pem",
                                            "governance: governance.p7s",   "permissions: permissions.p7s"};

TEST(DdsSecurityConfig, RelativePathsAreNextToTheConfigFile) {
  const PkiFiles& keys = pki();
  const std::string path = keys.file("daemon.yaml");
  write_text(path, security_yaml(kAllFiles));
  const imu::daemon::Config c = imu::daemon::load_config(path);
  EXPECT_TRUE(c.dds.security.enabled);
  EXPECT_EQ(c.dds.security.identity_ca, keys.file("identity_ca.pem"));
  EXPECT_EQ(c.dds.security.permissions, keys.file("permissions.p7s"));
  EXPECT_TRUE(c.dds.security.plugin_directory.empty());
  // Survives the --set path (config -> YAML -> config) unchanged.
  const imu::daemon::Config o = imu::daemon::with_overrides(c, {"dds.frame_id=base"});
  EXPECT_EQ(o.dds.security.private_key, keys.file("daemon_key.pem"));
  EXPECT_FALSE(c.dds.commands.enabled);
  EXPECT_EQ(c.dds.commands.allow, std::vector<std::string>{"status"});
}

TEST(DdsSecurityConfig, PreciseErrors) {
  const PkiFiles& keys = pki();
  const std::string path = keys.file("bad.yaml");
  const auto error_of = [&](const std::string& yaml) -> ConfigError {
    write_text(path, yaml);
    try {
      imu::daemon::load_config(path);
    } catch (const ConfigError& e) {
      return e;
    }
    ADD_FAILURE() << "accepted:\n" << yaml;
    return ConfigError("", 0, 0, "", "");
  };
  // Enabled without a key: points at the security section (line 6).
  std::vector<std::string> no_key = kAllFiles;
  no_key.erase(no_key.begin() + 2);
  ConfigError e = error_of(security_yaml(no_key));
  EXPECT_EQ(e.key_path(), "dds.security.private_key");
  EXPECT_EQ(e.line(), 6);
  EXPECT_NE(e.detail().find("no file is given"), std::string::npos) << e.what();

  // A missing file: at its own line (8 = the first path line + 0), named as resolved.
  std::vector<std::string> missing = kAllFiles;
  missing[0] = "identity_ca: nope.pem";
  e = error_of(security_yaml(missing));
  EXPECT_EQ(e.key_path(), "dds.security.identity_ca");
  EXPECT_EQ(e.line(), 8);
  EXPECT_NE(e.detail().find(keys.file("nope.pem") + "' does not exist"), std::string::npos) << e.what();

  // A plugin directory without the plugins.
  std::vector<std::string> plugins = kAllFiles;
  plugins.push_back("plugin_directory: /tmp");
  e = error_of(security_yaml(plugins));
  EXPECT_EQ(e.key_path(), "dds.security.plugin_directory");
  EXPECT_NE(e.detail().find("libdds_security_auth.so"), std::string::npos) << e.what();

  // An allow list with a command that does not exist, and one listed twice.
  const std::string board = "board:\n  kind: simulated\n  sensors:\n    - name: a\n";  // 4 lines
  e = error_of(board + "dds:\n  commands:\n    enabled: true\n    allow: [status, launch]\n");
  EXPECT_EQ(e.key_path(), "dds.commands.allow[1]");
  EXPECT_EQ(e.line(), 8);
  EXPECT_EQ(e.column(), 21);
  EXPECT_NE(e.detail().find("'launch' is not allowed; allowed values: calibrate, reload, reset_filter"),
            std::string::npos)
      << e.what();
  e = error_of(board + "dds:\n  commands:\n    allow:\n      - status\n      - status\n");
  EXPECT_EQ(e.key_path(), "dds.commands.allow[1]");
  EXPECT_EQ(e.line(), 9);
  EXPECT_NE(e.detail().find("listed twice"), std::string::npos) << e.what();

  // Disabled: the paths are not looked at.
  write_text(path, board + "dds:\n  security:\n    enabled: false\n    identity_ca: nope.pem\n");
  EXPECT_NO_THROW(imu::daemon::load_config(path));
}

TEST(DdsSecurityConfig, CheckConfigExits78) {
  const PkiFiles& keys = pki();
  const std::string path = keys.file("check.yaml");
  std::vector<std::string> missing = kAllFiles;
  missing[5] = "permissions: missing.p7s";
  write_text(path, security_yaml(missing));
  const std::string log = keys.file("check.log");
  const std::string cmd = "'" + imu::test::fusiond_path() + "' --check-config '" + path + "' >'" + log + "' 2>&1";
  const int status = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 78);
  const std::string out = imu::test::read_text(log);
  EXPECT_NE(out.find(path + ":13:"), std::string::npos) << out;
  EXPECT_NE(out.find("dds.security.permissions"), std::string::npos) << out;
}

}  // namespace
