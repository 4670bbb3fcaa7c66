#include "tools/imuctl/http_server.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace imu::tools {

namespace {

constexpr std::size_t kMaxRequestBytes = 16384;
constexpr std::size_t kMaxQueuedBytes = 1 << 20;
constexpr std::size_t kMaxClients = 64;

const char* reason_phrase(int status) {
  switch (status) {
    case 200: return "OK";
    case 400: return "Bad Request";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    default: return "Error";
  }
}

}  // namespace

bool is_loopback_address(const std::string& address) {
  if (address == "localhost") return true;
  in_addr a{};
  if (::inet_pton(AF_INET, address.c_str(), &a) != 1) return false;
  return (ntohl(a.s_addr) >> 24) == 127;
}

std::string sse_event(const std::string& event, const std::string& data) {
  return "event: " + event + "\ndata: " + data + "\n\n";
}

LoopbackHttpServer::LoopbackHttpServer(const std::string& address, int port, std::string events_path, Handler handler,
                                       std::function<std::string()> on_subscribe)
    : events_path_(std::move(events_path)), handler_(std::move(handler)), on_subscribe_(std::move(on_subscribe)) {
  if (!is_loopback_address(address))
    throw std::runtime_error("--bind " + address +
                             " refused: the viewer serves on loopback only (127.0.0.1); to watch from another "
                             "machine forward the port, e.g. ssh -L 8765:127.0.0.1:8765 HOST");
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(static_cast<std::uint16_t>(port));
  if (address == "localhost") {
    sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  } else {
    ::inet_pton(AF_INET, address.c_str(), &sa.sin_addr);
  }
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) throw std::runtime_error(std::string("socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&sa), sizeof sa) != 0 || ::listen(listen_fd_, 16) != 0) {
    const std::string reason = std::strerror(errno);
    ::close(listen_fd_);
    listen_fd_ = -1;
    throw std::runtime_error("cannot listen on " + address + ":" + std::to_string(port) + ": " + reason +
                             "; choose another --port (or 0 for any free one)");
  }
  socklen_t len = sizeof sa;
  ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&sa), &len);
  port_ = ntohs(sa.sin_port);
}

LoopbackHttpServer::~LoopbackHttpServer() {
  for (Client& c : clients_) ::close(c.fd);
  if (listen_fd_ >= 0) ::close(listen_fd_);
}

std::size_t LoopbackHttpServer::subscribers() const {
  std::size_t n = 0;
  for (const Client& c : clients_) n += c.streaming ? 1 : 0;
  return n;
}

void LoopbackHttpServer::accept_clients() {
  for (int i = 0; i < 16; ++i) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;
    if (clients_.size() >= kMaxClients) {
      ::close(fd);
      continue;
    }
    clients_.push_back({fd, {}, {}, false, false});
  }
}

void LoopbackHttpServer::handle_request(Client& c) {
  const std::size_t line_end = c.in.find("\r\n");
  const std::string line = c.in.substr(0, line_end);
  const std::size_t sp1 = line.find(' ');
  const std::size_t sp2 = sp1 == std::string::npos ? std::string::npos : line.find(' ', sp1 + 1);
  HttpResponse response;
  if (sp1 == std::string::npos || sp2 == std::string::npos) {
    response = {400, "text/plain; charset=utf-8", "bad request\n"};
  } else if (line.substr(0, sp1) != "GET") {
    response = {405, "text/plain; charset=utf-8", "only GET\n"};
  } else {
    std::string path = line.substr(sp1 + 1, sp2 - sp1 - 1);
    if (const std::size_t q = path.find('?'); q != std::string::npos) path.resize(q);
    if (path == events_path_) {
      c.streaming = true;
      c.out +=
          "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n"
          "Connection: keep-alive\r\n\r\nretry: 1000\n\n";
      if (on_subscribe_) c.out += on_subscribe_();
      return;
    }
    response = handler_(path);
  }
  c.out += "HTTP/1.1 " + std::to_string(response.status) + " " + reason_phrase(response.status) +
           "\r\nContent-Type: " + response.content_type +
           "\r\nContent-Length: " + std::to_string(response.body.size()) +
           "\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n" + response.body;
  c.close_after_write = true;
}

bool LoopbackHttpServer::write_some(Client& c) {
  while (!c.out.empty()) {
    const ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL);
    if (n < 0) return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
    c.out.erase(0, static_cast<std::size_t>(n));
  }
  return !c.close_after_write;
}

void LoopbackHttpServer::poll(int timeout_ms) {
  std::vector<pollfd> fds;
  fds.push_back({listen_fd_, POLLIN, 0});
  for (const Client& c : clients_) fds.push_back({c.fd, static_cast<short>(POLLIN | (c.out.empty() ? 0 : POLLOUT)), 0});
  if (::poll(fds.data(), fds.size(), timeout_ms) <= 0) return;
  std::vector<bool> keep(clients_.size(), true);
  for (std::size_t i = 0; i < clients_.size(); ++i) {
    Client& c = clients_[i];
    const short revents = fds[i + 1].revents;
    if (revents & (POLLERR | POLLNVAL)) {
      keep[i] = false;
      continue;
    }
    if (revents & (POLLIN | POLLHUP)) {
      char buffer[4096];
      const ssize_t n = ::recv(c.fd, buffer, sizeof buffer, 0);
      if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
        keep[i] = false;  // the browser went away
        continue;
      }
      if (n > 0 && !c.streaming && !c.close_after_write) {
        c.in.append(buffer, static_cast<std::size_t>(n));
        if (c.in.size() > kMaxRequestBytes) {
          keep[i] = false;
          continue;
        }
        if (c.in.find("\r\n\r\n") != std::string::npos) handle_request(c);
      }
    }
    if (!c.out.empty() || c.close_after_write) keep[i] = write_some(c);
  }
  std::vector<Client> kept;
  for (std::size_t i = 0; i < clients_.size(); ++i) {
    if (keep[i]) {
      kept.push_back(std::move(clients_[i]));
    } else {
      ::close(clients_[i].fd);
    }
  }
  clients_ = std::move(kept);
  if (fds[0].revents & POLLIN) accept_clients();
}

void LoopbackHttpServer::broadcast(const std::string& event, const std::string& data) {
  const std::string text = sse_event(event, data);
  for (Client& c : clients_) {
    if (!c.streaming) continue;
    if (c.out.size() > kMaxQueuedBytes) {
      c.close_after_write = true;  // too slow: its queue is dropped at the next write
      c.out.clear();
      continue;
    }
    c.out += text;
  }
}

}  // namespace imu::tools
