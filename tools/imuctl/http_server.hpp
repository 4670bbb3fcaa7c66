// A small HTTP/1.1 server for `imuctl view`: loopback only, one thread, poll(), plain GET
// requests answered from a handler, and Server-Sent Events streams (text/event-stream) that
// broadcast() feeds. Not a general web server: no keep-alive, no request bodies.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace imu::tools {

// True for the addresses the viewer may bind to: 127.0.0.0/8 and "localhost".
bool is_loopback_address(const std::string& address);

struct HttpResponse {
  int status = 200;
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;
};

class LoopbackHttpServer {
 public:
  using Handler = std::function<HttpResponse(const std::string& path)>;
  // SSE clients are those requesting `events_path`; `on_subscribe` returns what a new
  // subscriber gets first (e.g. the latest state). Throws std::runtime_error (refused
  // address, port in use) with the fix in the message.
  LoopbackHttpServer(const std::string& address, int port, std::string events_path, Handler handler,
                     std::function<std::string()> on_subscribe = {});
  ~LoopbackHttpServer();
  LoopbackHttpServer(const LoopbackHttpServer&) = delete;
  LoopbackHttpServer& operator=(const LoopbackHttpServer&) = delete;

  int port() const { return port_; }  // the bound port (useful with port 0)
  // Accepts, reads, answers and writes for up to timeout_ms.
  void poll(int timeout_ms);
  // Queues one event for every SSE client; a client that cannot keep up (over 1 MiB queued)
  // is dropped rather than let memory grow.
  void broadcast(const std::string& event, const std::string& data);
  std::size_t subscribers() const;

 private:
  struct Client {
    int fd = -1;
    std::string in;
    std::string out;
    bool streaming = false;
    bool close_after_write = false;
  };
  void accept_clients();
  void handle_request(Client& c);
  bool write_some(Client& c);  // false: drop the client

  int listen_fd_ = -1;
  int port_ = 0;
  std::string events_path_;
  Handler handler_;
  std::function<std::string()> on_subscribe_;
  std::vector<Client> clients_;
};

// "event: NAME\ndata: DATA\n\n" (DATA must be one line).
std::string sse_event(const std::string& event, const std::string& data);

}  // namespace imu::tools
