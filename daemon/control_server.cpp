#include "daemon/control_server.hpp"

#include <fcntl.h>
#include <grp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "daemon/control_protocol.hpp"
#include "daemon/realtime.hpp"

namespace imu::daemon {
namespace {

std::runtime_error errno_failure(const std::string& what) {
  return std::runtime_error(what + ": " + std::strerror(errno));
}

sockaddr_un make_address(const std::string& path) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.size() >= sizeof addr.sun_path)
    throw std::runtime_error("control socket path too long (max " + std::to_string(sizeof addr.sun_path - 1) +
                             " bytes): " + path);
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  return addr;
}

bool write_all(int fd, const std::string& data) {
  std::size_t sent = 0;
  for (int attempts = 0; sent < data.size() && attempts < 1000; ++attempts) {
    const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n > 0) {
      sent += static_cast<std::size_t>(n);
    } else if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
      pollfd p{fd, POLLOUT, 0};
      ::poll(&p, 1, 100);
    } else {
      return false;
    }
  }
  return sent == data.size();
}

struct Client {
  int fd = -1;
  std::string buffer;
  ControlRateWindow rate;
  bool close_after_write = false;
};

}  // namespace

ControlServer::ControlServer(ControlServerOptions options) : options_(std::move(options)) {}

ControlServer::~ControlServer() { stop(); }

void ControlServer::start() {
  const sockaddr_un addr = make_address(options_.socket_path);
  listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (listen_fd_ < 0) throw errno_failure("control socket");
  // A socket file left by a previous run that died: remove it only if nobody answers on it.
  struct stat st {};
  if (::lstat(options_.socket_path.c_str(), &st) == 0) {
    if (!S_ISSOCK(st.st_mode))
      throw std::runtime_error("control socket path exists and is not a socket: " + options_.socket_path);
    const int probe = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    const bool alive = probe >= 0 && ::connect(probe, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0;
    if (probe >= 0) ::close(probe);
    if (alive) throw std::runtime_error("another daemon is already listening on " + options_.socket_path);
    ::unlink(options_.socket_path.c_str());
  }
  // Bind with a tight umask so the socket never exists with wider permissions.
  const mode_t old_mask = ::umask(0177);
  const int bound = ::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr);
  ::umask(old_mask);
  if (bound != 0) throw errno_failure("bind control socket " + options_.socket_path);
  if (!options_.group.empty()) {
    const group* g = ::getgrnam(options_.group.c_str());
    if (g == nullptr) throw std::runtime_error("control socket group '" + options_.group + "' does not exist");
    if (::chown(options_.socket_path.c_str(), static_cast<uid_t>(-1), g->gr_gid) != 0)
      throw errno_failure("chgrp " + options_.group + " " + options_.socket_path);
  }
  if (::chmod(options_.socket_path.c_str(), static_cast<mode_t>(options_.mode)) != 0)
    throw errno_failure("chmod control socket " + options_.socket_path);
  if (::listen(listen_fd_, 16) != 0) throw errno_failure("listen on control socket");
  if (::pipe2(wake_pipe_, O_CLOEXEC | O_NONBLOCK) != 0) throw errno_failure("pipe");
  running_ = true;
  thread_ = std::thread([this] {
    name_current_thread("imu-control");
    run();
  });
}

void ControlServer::stop() {
  if (running_.exchange(false)) {
    const char byte = 1;
    [[maybe_unused]] const ssize_t n = ::write(wake_pipe_[1], &byte, 1);
    if (thread_.joinable()) thread_.join();
  }
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    ::unlink(options_.socket_path.c_str());
    listen_fd_ = -1;
  }
  for (int& fd : wake_pipe_) {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
}

std::string ControlServer::handle_line(const std::string& line) {
  requests_.fetch_add(1);
  nlohmann::json request;
  ControlError error;
  if (!parse_control_request(line, request, error)) {
    rejected_.fetch_add(1);
    return make_control_error(nullptr, error).dump() + "\n";
  }
  bool failed = false;
  const nlohmann::json reply = commands_.dispatch(request, &failed);
  if (failed) rejected_.fetch_add(1);
  return reply.dump() + "\n";
}

void ControlServer::run() {
  std::vector<Client> clients;
  std::vector<pollfd> fds;
  while (running_) {
    fds.clear();
    fds.push_back({wake_pipe_[0], POLLIN, 0});
    fds.push_back({listen_fd_, POLLIN, 0});
    for (const Client& c : clients) fds.push_back({c.fd, POLLIN, 0});
    if (::poll(fds.data(), fds.size(), 500) < 0 && errno != EINTR) break;
    if (fds[0].revents != 0) break;
    if ((fds[1].revents & POLLIN) != 0) {
      const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
      if (fd >= 0) {
        if (static_cast<int>(clients.size()) >= options_.max_clients) {
          write_all(fd, make_control_error(nullptr, {"busy", "too many control clients"}).dump() + "\n");
          ::close(fd);
        } else {
          Client client;
          client.fd = fd;
          client.rate.start = std::chrono::steady_clock::now();
          clients.push_back(std::move(client));
        }
      }
    }
    for (std::size_t i = 2; i < fds.size(); ++i) {
      Client& client = clients[i - 2];
      if (fds[i].revents == 0) continue;
      char chunk[4096];
      const ssize_t n = ::recv(client.fd, chunk, sizeof chunk, 0);
      if (n <= 0) {
        if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
        client.close_after_write = true;
        continue;
      }
      client.buffer.append(chunk, static_cast<std::size_t>(n));
      for (std::size_t newline = client.buffer.find('\n'); newline != std::string::npos;
           newline = client.buffer.find('\n')) {
        const std::string line = client.buffer.substr(0, newline);
        client.buffer.erase(0, newline + 1);
        std::string reply;
        if (!client.rate.admit(std::chrono::steady_clock::now(), options_.max_requests_per_second)) {
          rejected_.fetch_add(1);
          reply = make_control_error(nullptr,
                                     {"rate_limited", "more than " + std::to_string(options_.max_requests_per_second) +
                                                          " requests per second"})
                      .dump() +
                  "\n";
        } else if (line.size() > options_.max_request_bytes) {
          rejected_.fetch_add(1);
          reply = make_control_error(nullptr, {"too_large", "request exceeds " +
                                                                std::to_string(options_.max_request_bytes) + " bytes"})
                      .dump() +
                  "\n";
        } else {
          reply = handle_line(line);
        }
        if (!write_all(client.fd, reply)) client.close_after_write = true;
      }
      if (client.buffer.size() > options_.max_request_bytes) {
        rejected_.fetch_add(1);
        write_all(client.fd, make_control_error(nullptr, {"too_large", "request exceeds " +
                                                                           std::to_string(options_.max_request_bytes) +
                                                                           " bytes without a newline"})
                                     .dump() +
                                 "\n");
        client.close_after_write = true;
      }
    }
    for (std::size_t i = clients.size(); i-- > 0;) {
      if (clients[i].close_after_write) {
        ::close(clients[i].fd);
        clients.erase(clients.begin() + static_cast<std::ptrdiff_t>(i));
      }
    }
  }
  for (Client& c : clients) ::close(c.fd);
}

nlohmann::json control_request(const std::string& socket_path, const nlohmann::json& request, int timeout_ms) {
  sockaddr_un addr{};
  try {
    addr = make_address(socket_path);
  } catch (const std::exception& e) {
    throw ControlUnavailable{e.what()};
  }
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw ControlUnavailable{std::string("socket: ") + std::strerror(errno)};
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    const std::string reason = std::strerror(errno);
    ::close(fd);
    throw ControlUnavailable{"cannot connect to " + socket_path + ": " + reason};
  }
  std::string out = request.dump() + "\n";
  if (!write_all(fd, out)) {
    ::close(fd);
    throw ControlUnavailable{"cannot send to " + socket_path};
  }
  std::string buffer;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (buffer.find('\n') == std::string::npos) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      ::close(fd);
      throw ControlUnavailable{"no reply from " + socket_path + " within " + std::to_string(timeout_ms) + " ms"};
    }
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char chunk[4096];
    const ssize_t n = ::recv(fd, chunk, sizeof chunk, 0);
    if (n <= 0) {
      ::close(fd);
      throw ControlUnavailable{"connection closed by " + socket_path};
    }
    buffer.append(chunk, static_cast<std::size_t>(n));
  }
  ::close(fd);
  const nlohmann::json reply = nlohmann::json::parse(buffer.substr(0, buffer.find('\n')), nullptr, false);
  if (reply.is_discarded()) throw ControlUnavailable{"malformed reply from " + socket_path};
  return reply;
}

}  // namespace imu::daemon
