// imuctl view against imu-fusiond on the simulated board (DDS domain 181): the page is
// self-contained (no absolute URL), the SSE stream carries unit quaternions whose yaw is the
// published yaw, and health with every sensor; a non-loopback --bind is refused.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "fusion/rotation.hpp"
#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools {
namespace {

using namespace testing_support;

constexpr int kViewDomain = 181;

// GET `path` from 127.0.0.1:port; reads until `enough(text)` or the time limit.
template <class Enough>
std::string http_get(int port, const std::string& path, Enough enough, int timeout_ms = 15000) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(static_cast<std::uint16_t>(port));
  sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string text;
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&sa), sizeof sa) != 0) {
    ::close(fd);
    return text;
  }
  const std::string request = "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  ::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < deadline && !enough(text)) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 200) <= 0) continue;
    char buffer[8192];
    const ssize_t n = ::recv(fd, buffer, sizeof buffer, 0);
    if (n <= 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
  }
  ::close(fd);
  return text;
}

std::vector<nlohmann::json> events_named(const std::string& stream, const std::string& name) {
  std::vector<nlohmann::json> out;
  const std::string marker = "event: " + name + "\ndata: ";
  for (std::size_t at = stream.find(marker); at != std::string::npos; at = stream.find(marker, at + 1)) {
    const std::size_t start = at + marker.size();
    const std::size_t end = stream.find("\n\n", start);
    if (end == std::string::npos) break;
    out.push_back(nlohmann::json::parse(stream.substr(start, end - start)));
  }
  return out;
}

class ViewCommand : public test::ImuctlTest {};

TEST_F(ViewCommand, ServesTheSelfContainedPageAndLiveEvents) {
  DaemonProcess daemon(dir_, write_sim_config(dir_, kViewDomain));
  ASSERT_TRUE(wait_until_publishing(dir_, kViewDomain)) << daemon.log();
  // The viewer, in the background for at most 40 s; its first stdout line is the URL.
  const fs::path out = dir_ / "view.out";
  const std::string cmd = "'" + imuctl_ + "' view --port 0 --domain " + std::to_string(kViewDomain) +
                          " --duration 40 >'" + out.string() + "' 2>'" + (dir_ / "view.err").string() + "' & echo $!";
  FILE* p = ::popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  int view_pid = 0;
  ASSERT_EQ(std::fscanf(p, "%d", &view_pid), 1);
  ::pclose(p);
  int port = 0;
  for (int i = 0; i < 200 && port == 0; ++i) {
    const std::string text = slurp(out);
    if (text.rfind("http://127.0.0.1:", 0) == 0 && text.find('\n') != std::string::npos)
      port = std::stoi(text.substr(17));
    else
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_GT(port, 0) << slurp(dir_ / "view.err");

  const std::string page =
      http_get(port, "/", [](const std::string& t) { return t.find("</html>") != std::string::npos; });
  ASSERT_EQ(page.rfind("HTTP/1.1 200", 0), 0u) << page.substr(0, 200);
  const std::string body = page.substr(page.find("\r\n\r\n") + 4);
  EXPECT_NE(body.find("<canvas id=\"board\""), std::string::npos);
  EXPECT_NE(body.find("<canvas id=\"horizon\""), std::string::npos);
  EXPECT_NE(body.find("<canvas id=\"tape\""), std::string::npos);
  EXPECT_NE(body.find("new EventSource(\"events\")"), std::string::npos) << "relative SSE URL";
  EXPECT_EQ(body.find("http:"), std::string::npos) << "no absolute URL of any kind";
  EXPECT_EQ(body.find("https:"), std::string::npos);
  EXPECT_EQ(body.find("src="), std::string::npos) << "no external script or image";
  EXPECT_EQ(body.find("<link"), std::string::npos) << "no external stylesheet or font";
  EXPECT_EQ(body.find("//"), body.find("// ")) << "no protocol-relative URL";

  const std::string missing =
      http_get(port, "/nothing", [](const std::string& t) { return t.find("\r\n\r\n") != std::string::npos; });
  EXPECT_EQ(missing.rfind("HTTP/1.1 404", 0), 0u);

  const std::string stream = http_get(port, "/events", [](const std::string& t) {
    return events_named(t, "attitude").size() >= 5 && !events_named(t, "health").empty();
  });
  EXPECT_NE(stream.find("Content-Type: text/event-stream"), std::string::npos);
  const auto attitudes = events_named(stream, "attitude");
  ASSERT_GE(attitudes.size(), 5u) << stream.substr(0, 500);
  std::uint64_t last_cycle = 0;
  for (const auto& a : attitudes) {
    const auto& q = a["q"];
    const fusion::Quat quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
    EXPECT_NEAR(quat.norm(), 1.0, 1e-6);
    // The drawn yaw is the published one: the event's yaw is the quaternion's.
    const fusion::YawPitchRoll ypr = fusion::yaw_pitch_roll_from(quat);
    EXPECT_NEAR(std::remainder(fusion::rad_to_deg(ypr.yaw_rad) - a["ypr_deg"][0].get<double>(), 360.0), 0.0, 1e-6);
    EXPECT_EQ(a["world_frame"], "enu");
    EXPECT_GT(a["cycle"].get<std::uint64_t>(), last_cycle);
    last_cycle = a["cycle"].get<std::uint64_t>();
  }
  // The simulated board turns (sim.yaml: rotation): the attitude changes over the events.
  const auto& first = attitudes.front()["q"];
  const auto& last = attitudes.back()["q"];
  EXPECT_GT(std::abs(first[0].get<double>() - last[0].get<double>()) +
                std::abs(first[3].get<double>() - last[3].get<double>()),
            1e-6);
  const auto health = events_named(stream, "health");
  ASSERT_FALSE(health.empty());
  ASSERT_EQ(health.front()["sensors"].size(), 4u);
  EXPECT_EQ(health.front()["sensors"][0]["name"], "imu0");
  ::kill(view_pid, SIGTERM);
  for (int i = 0; i < 100 && ::kill(view_pid, 0) == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_NE(::kill(view_pid, 0), 0) << "view stops on SIGTERM";
}

TEST_F(ViewCommand, RefusesNonLoopbackAddresses) {
  // Only the wildcard and names: no other host address is ever written into a test.
  for (const char* address : {"0.0.0.0", "::", "any-host"}) {
    const RunResult r = run_program(dir_, {imuctl_, "view", "--bind", address, "--port", "0", "--duration", "1"});
    EXPECT_EQ(r.exit_code, 2) << address;
    EXPECT_NE(r.err.find("loopback only"), std::string::npos) << r.err;
  }
}

}  // namespace
}  // namespace imu::tools
