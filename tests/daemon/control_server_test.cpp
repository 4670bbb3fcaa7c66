// The control socket answers every request — malformed, oversized, unknown or valid — with a
// reply, and carries on serving afterwards.
#include "daemon/control_server.hpp"

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <memory>
#include <string>

namespace {

using imu::daemon::control_request;
using imu::daemon::ControlFailure;
using imu::daemon::ControlServer;
using imu::daemon::ControlServerOptions;
using nlohmann::json;

std::string temp_socket_path() { return "/tmp/imu-control-test-" + std::to_string(::getpid()) + ".sock"; }

// Sends raw bytes and reads one reply line (bounded).
std::string raw_exchange(const std::string& path, const std::string& bytes) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  std::size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;
    sent += static_cast<std::size_t>(n);
  }
  timeval tv{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::string reply;
  char c = 0;
  for (int i = 0; i < 100000 && ::recv(fd, &c, 1, 0) == 1 && c != '\n'; ++i) reply += c;
  ::close(fd);
  return reply;
}

class ControlServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ControlServerOptions options;
    options.socket_path = path_;
    options.max_request_bytes = 1024;
    options.max_requests_per_second = 20;
    server_ = std::make_unique<ControlServer>(options);
    server_->add_handler("version", [](const json&) { return json{{"version", "test"}}; });
    server_->add_handler("fail", [](const json&) -> json { throw ControlFailure{"failed", "as asked"}; });
    server_->add_handler("echo", [](const json& r) { return json{{"arg", r.value("arg", 0)}}; });
    server_->start();
  }
  void TearDown() override { server_->stop(); }
  std::string path_ = temp_socket_path();
  std::unique_ptr<ControlServer> server_;
};

TEST_F(ControlServerTest, SocketModeIs0660) {
  struct stat st {};
  ASSERT_EQ(::stat(path_.c_str(), &st), 0);
  EXPECT_TRUE(S_ISSOCK(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777, 0660u);
}

TEST_F(ControlServerTest, ValidRequestGetsResultWithItsId) {
  const json reply = control_request(path_, {{"v", 1}, {"id", 7}, {"cmd", "echo"}, {"arg", 42}});
  EXPECT_TRUE(reply["ok"].get<bool>());
  EXPECT_EQ(reply["id"], 7);
  EXPECT_EQ(reply["result"]["arg"], 42);
}

TEST_F(ControlServerTest, MalformedUnknownAndFailingRequestsGetErrorsAndServerCarriesOn) {
  for (const std::string& bad :
       {std::string("not json\n"), std::string("[1,2]\n"), std::string("{\"v\":1}\n"), std::string("{\"cmd\": 5}\n"),
        std::string("{\"v\":99,\"cmd\":\"version\"}\n"), std::string("\xff\xfe{\n")}) {
    const json reply = json::parse(raw_exchange(path_, bad));
    EXPECT_FALSE(reply["ok"].get<bool>()) << bad;
    EXPECT_TRUE(reply["error"]["code"] == "bad_request" || reply["error"]["code"] == "unsupported_version") << bad;
  }
  EXPECT_EQ(control_request(path_, {{"cmd", "nope"}})["error"]["code"], "unknown_command");
  const json failed = control_request(path_, {{"cmd", "fail"}});
  EXPECT_EQ(failed["error"]["code"], "failed");
  EXPECT_EQ(failed["error"]["message"], "as asked");
  EXPECT_TRUE(control_request(path_, {{"cmd", "version"}})["ok"].get<bool>());
}

TEST_F(ControlServerTest, OversizedRequestRefused) {
  const json reply = json::parse(raw_exchange(path_, std::string(4000, 'x')));
  EXPECT_EQ(reply["error"]["code"], "too_large");
  EXPECT_TRUE(control_request(path_, {{"cmd", "version"}})["ok"].get<bool>());
}

TEST_F(ControlServerTest, RequestFloodIsRateLimited) {
  std::string burst;
  for (int i = 0; i < 60; ++i) burst += "{\"cmd\":\"version\"}\n";
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path_.c_str(), sizeof addr.sun_path - 1);
  ASSERT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::send(fd, burst.data(), burst.size(), MSG_NOSIGNAL), static_cast<ssize_t>(burst.size()));
  timeval tv{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::string all;
  char chunk[4096];
  int newlines = 0;
  for (int i = 0; i < 1000 && newlines < 60; ++i) {
    const ssize_t n = ::recv(fd, chunk, sizeof chunk, 0);
    if (n <= 0) break;
    all.append(chunk, static_cast<std::size_t>(n));
    newlines = static_cast<int>(std::count(all.begin(), all.end(), '\n'));
  }
  ::close(fd);
  EXPECT_EQ(newlines, 60);  // every request answered
  EXPECT_NE(all.find("rate_limited"), std::string::npos);
}

TEST(ControlClient, UnreachableSocketIsReportedNotCrashed) {
  EXPECT_THROW(control_request("/tmp/definitely-not-there.sock", {{"cmd", "status"}}), imu::daemon::ControlUnavailable);
}

}  // namespace
