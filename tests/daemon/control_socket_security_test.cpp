// Who may talk to the control socket: its owner and members of its group, nobody else. A
// forked child drops to an unprivileged uid (65534, nobody) and tries to connect: refused
// with EACCES by the socket file's mode 0660 when it is outside the group; let in when its
// gid is the socket's group. Needs root to change uid (CI runs the suite as root); skipped
// otherwise. Request size and rate limits are in control_server_test.cpp.
#include <grp.h>
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <memory>
#include <string>

#include "daemon/control_server.hpp"

namespace {

using imu::daemon::ControlServer;
using imu::daemon::ControlServerOptions;

constexpr uid_t kNobody = 65534;

// Child exit codes: what connect() said.
constexpr int kConnected = 10;
constexpr int kRefusedEacces = 11;
constexpr int kOtherError = 12;
constexpr int kSetupFailed = 13;

// Forks; the child becomes uid/gid (no supplementary groups), connects, and exits with what
// happened. Returns that code (or -1 if the child died otherwise).
int connect_as(uid_t uid, gid_t gid, const std::string& path) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    // Only async-signal-safe calls from here: the parent has other threads.
    if (::setgroups(0, nullptr) != 0 || ::setgid(gid) != 0 || ::setuid(uid) != 0) ::_exit(kSetupFailed);
    if (::getuid() != uid || ::geteuid() != uid) ::_exit(kSetupFailed);
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) ::_exit(kSetupFailed);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::memcpy(addr.sun_path, path.c_str(), std::min(path.size(), sizeof addr.sun_path - 1));
    if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) ::_exit(kConnected);
    ::_exit(errno == EACCES ? kRefusedEacces : kOtherError);
  }
  if (pid < 0) return -1;
  int status = 0;
  for (int i = 0; i < 100 && ::waitpid(pid, &status, 0) < 0 && errno == EINTR; ++i) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

class ControlSocketSecurity : public ::testing::Test {
 protected:
  void SetUp() override {
    if (::geteuid() != 0) GTEST_SKIP() << "needs root to switch to another uid";
  }
  void start(const std::string& group) {
    ControlServerOptions options;
    options.socket_path = path_;
    options.group = group;
    server_ = std::make_unique<ControlServer>(options);
    server_->add_handler("version", [](const nlohmann::json&) { return nlohmann::json{{"version", "t"}}; });
    server_->start();
  }
  void TearDown() override {
    if (server_) server_->stop();
  }
  // In /tmp, which every uid may search: only the socket's own mode keeps others out.
  std::string path_ = "/tmp/imu-control-security-" + std::to_string(::getpid()) + ".sock";
  std::unique_ptr<ControlServer> server_;
};

TEST_F(ControlSocketSecurity, UserOutsideTheGroupIsRefusedWithEacces) {
  start("");  // the service's own group: root's here
  struct stat st {};
  ASSERT_EQ(::stat(path_.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0660u);
  EXPECT_EQ(st.st_gid, ::getegid());
  ASSERT_NE(st.st_gid, static_cast<gid_t>(kNobody));
  EXPECT_EQ(connect_as(kNobody, kNobody, path_), kRefusedEacces);
  // The refusal is the file's mode, not a dead server: root still gets in.
  EXPECT_TRUE(imu::daemon::control_request(path_, {{"cmd", "version"}})["ok"].get<bool>());
}

TEST_F(ControlSocketSecurity, MemberOfTheSocketGroupIsLetIn) {
  const group* g = ::getgrgid(kNobody);
  if (g == nullptr) GTEST_SKIP() << "no group with gid 65534 on this system";
  start(g->gr_name);
  struct stat st {};
  ASSERT_EQ(::stat(path_.c_str(), &st), 0);
  EXPECT_EQ(st.st_gid, static_cast<gid_t>(kNobody));
  // Same unprivileged uid both times; only the group decides.
  EXPECT_EQ(connect_as(kNobody, kNobody, path_), kConnected);
  EXPECT_EQ(connect_as(kNobody, kNobody - 1, path_), kRefusedEacces);
}

}  // namespace
