// The `imuctl view` page in headless Chromium (Debian's /usr/bin/chromium) against imu-fusiond
// on the simulated board, which turns (config/sim.yaml: sim.motion.kind rotation), on DDS
// domain 180. The test records every attitude the daemon publishes, loads the page twice in
// two browser runs some seconds apart and checks that the drawing changed (pixels of the 3D
// board and of the heading tape in the two screenshots) and that the yaw the page drew is the
// yaw published for the cycle it says it drew.
//
// Why the DevTools protocol over --remote-debugging-pipe and not `--screenshot` / `--dump-dom`:
// those capture at the page's load event, before the first attitude event has arrived on the
// never-ending SSE stream, and `--virtual-time-budget` never expires while that stream is
// open (virtual time pauses while a fetch is pending). Over the pipe the test waits until the
// page has drawn live samples, then freezes it (closes its EventSource), and reads the DOM and
// takes the screenshot of the same drawn sample.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "ImuFusion.h"
#include "daemon/dds_entities.hpp"
#include "daemon/dds_reader.hpp"
#include "tests/tools/imuctl_test_support.hpp"

namespace imu::tools {
namespace {

using namespace testing_support;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

constexpr int kBrowserDomain = 180;
constexpr const char* kChromium = "/usr/bin/chromium";

// ---------------------------------------------------------------- base64 and PNG

std::string base64_decode(const std::string& text) {
  std::string out;
  std::uint32_t bits = 0;
  int nbits = 0;
  for (const char ch : text) {
    int v = -1;
    if (ch >= 'A' && ch <= 'Z')
      v = ch - 'A';
    else if (ch >= 'a' && ch <= 'z')
      v = ch - 'a' + 26;
    else if (ch >= '0' && ch <= '9')
      v = ch - '0' + 52;
    else if (ch == '+')
      v = 62;
    else if (ch == '/')
      v = 63;
    if (v < 0) continue;  // padding, line breaks
    bits = (bits << 6) | static_cast<std::uint32_t>(v);
    nbits += 6;
    if (nbits >= 8) {
      nbits -= 8;
      out.push_back(static_cast<char>((bits >> nbits) & 0xffu));
    }
  }
  return out;
}

struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;                // 3 (RGB) or 4 (RGBA)
  std::vector<std::uint8_t> data;  // row-major, unfiltered
  const std::uint8_t* pixel(int x, int y) const {
    return &data[(static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x)) *
                 static_cast<std::size_t>(channels)];
  }
};

std::uint32_t be32(const std::string& s, std::size_t at) {
  return (static_cast<std::uint32_t>(static_cast<unsigned char>(s[at])) << 24) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 1])) << 16) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 2])) << 8) |
         static_cast<std::uint32_t>(static_cast<unsigned char>(s[at + 3]));
}

// Decodes the PNGs Chromium writes (8-bit RGB or RGBA, not interlaced), checking the
// signature, every chunk's CRC and the data length; `why` says what is wrong otherwise.
std::optional<Image> decode_png(const std::string& png, std::string& why) {
  static const std::string kSignature("\x89PNG\r\n\x1a\n", 8);
  if (png.compare(0, 8, kSignature) != 0) {
    why = "no PNG signature";
    return std::nullopt;
  }
  Image img;
  std::string idat;
  bool ended = false;
  for (std::size_t at = 8; at + 12 <= png.size() && !ended;) {
    const std::uint32_t length = be32(png, at);
    if (at + 12 + length > png.size()) break;
    const std::string type = png.substr(at + 4, 4);
    const auto* chunk = reinterpret_cast<const Bytef*>(png.data() + at + 4);
    if (::crc32(0, chunk, 4 + length) != be32(png, at + 8 + length)) {
      why = "bad CRC in chunk " + type;
      return std::nullopt;
    }
    if (type == "IHDR") {
      img.width = static_cast<int>(be32(png, at + 8));
      img.height = static_cast<int>(be32(png, at + 12));
      const int depth = png[at + 16], color = png[at + 17], interlace = png[at + 20];
      if (depth != 8 || (color != 2 && color != 6) || interlace != 0) {
        why = "unexpected PNG format (depth " + std::to_string(depth) + ", colour type " + std::to_string(color) + ")";
        return std::nullopt;
      }
      img.channels = color == 6 ? 4 : 3;
    } else if (type == "IDAT") {
      idat.append(png, at + 8, length);
    } else if (type == "IEND") {
      ended = true;
    }
    at += 12 + length;
  }
  if (!ended || img.width <= 0 || img.height <= 0 || idat.empty()) {
    why = "truncated PNG (no IHDR, IDAT or IEND)";
    return std::nullopt;
  }
  const std::size_t stride = static_cast<std::size_t>(img.width) * static_cast<std::size_t>(img.channels);
  std::vector<std::uint8_t> raw((stride + 1) * static_cast<std::size_t>(img.height));
  uLongf raw_size = static_cast<uLongf>(raw.size());
  if (::uncompress(raw.data(), &raw_size, reinterpret_cast<const Bytef*>(idat.data()),
                   static_cast<uLong>(idat.size())) != Z_OK ||
      raw_size != raw.size()) {
    why = "image data does not inflate to width x height";
    return std::nullopt;
  }
  img.data.resize(stride * static_cast<std::size_t>(img.height));
  const std::size_t bpp = static_cast<std::size_t>(img.channels);
  for (std::size_t y = 0; y < static_cast<std::size_t>(img.height); ++y) {
    const std::uint8_t filter = raw[y * (stride + 1)];
    const std::uint8_t* in = &raw[y * (stride + 1) + 1];
    std::uint8_t* row = &img.data[y * stride];
    const std::uint8_t* up = y > 0 ? &img.data[(y - 1) * stride] : nullptr;
    for (std::size_t i = 0; i < stride; ++i) {
      const int a = i >= bpp ? row[i - bpp] : 0, b = up ? up[i] : 0, c = (up && i >= bpp) ? up[i - bpp] : 0;
      int predicted = 0;
      switch (filter) {
        case 0: predicted = 0; break;
        case 1: predicted = a; break;
        case 2: predicted = b; break;
        case 3: predicted = (a + b) / 2; break;
        case 4: {
          const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
          predicted = (pa <= pb && pa <= pc) ? a : (pb <= pc ? b : c);
          break;
        }
        default: why = "bad filter type " + std::to_string(filter); return std::nullopt;
      }
      row[i] = static_cast<std::uint8_t>((in[i] + predicted) & 0xff);
    }
  }
  return img;
}

struct Rect {
  int x = 0, y = 0, width = 0, height = 0;
};

// Pixels inside `r` whose colour differs between a and b by more than a little in any channel.
int differing_pixels(const Image& a, const Image& b, const Rect& r) {
  int n = 0;
  for (int y = std::max(0, r.y); y < std::min({a.height, b.height, r.y + r.height}); ++y)
    for (int x = std::max(0, r.x); x < std::min({a.width, b.width, r.x + r.width}); ++x)
      for (int k = 0; k < 3; ++k)
        if (std::abs(a.pixel(x, y)[k] - b.pixel(x, y)[k]) > 8) {
          ++n;
          break;
        }
  return n;
}

// ---------------------------------------------------------------- child processes

// A program in a process group of its own (Chromium forks zygote, GPU and renderer
// processes): the destructor ends the whole group, SIGTERM first, SIGKILL after 5 s.
class ChildGroup {
 public:
  // `fd_map`: {child fd, parent fd} pairs; `env` replaces the environment when not empty.
  ChildGroup(const std::vector<std::string>& argv, const fs::path& log,
             const std::vector<std::pair<int, int>>& fd_map = {}, const std::vector<std::string>& env = {}) {
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    for (const auto& [child_fd, parent_fd] : fd_map) posix_spawn_file_actions_adddup2(&actions, parent_fd, child_fd);
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP);
    posix_spawnattr_setpgroup(&attr, 0);
    std::vector<std::string> args = argv, envs = env;
    std::vector<char*> cargv, cenv;
    for (std::string& a : args) cargv.push_back(a.data());
    cargv.push_back(nullptr);
    for (std::string& e : envs) cenv.push_back(e.data());
    cenv.push_back(nullptr);
    if (posix_spawn(&pid_, args[0].c_str(), &actions, &attr, cargv.data(), env.empty() ? environ : cenv.data()) != 0)
      pid_ = -1;
    posix_spawnattr_destroy(&attr);
    posix_spawn_file_actions_destroy(&actions);
  }
  ~ChildGroup() { stop(); }
  ChildGroup(const ChildGroup&) = delete;
  ChildGroup& operator=(const ChildGroup&) = delete;

  bool started() const { return pid_ > 0; }
  // Gives the leader `grace` to exit by itself, then SIGTERM to the group, 5 s, SIGKILL to what
  // is left of it (renderer and zygote processes can outlive the leader). The leader is reaped
  // last (WNOWAIT before), so the pid that names the group cannot be reused meanwhile.
  void stop(std::chrono::milliseconds grace = 0ms) {
    if (pid_ <= 0) return;
    const auto exited_within = [this](std::chrono::milliseconds t) {
      for (const auto end = Clock::now() + t;;) {
        siginfo_t info{};
        if (::waitid(P_PID, static_cast<id_t>(pid_), &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == pid_)
          return true;
        if (Clock::now() >= end) return false;
        std::this_thread::sleep_for(20ms);
      }
    };
    if (!exited_within(grace)) {
      ::kill(-pid_, SIGTERM);
      exited_within(5000ms);
    }
    ::kill(-pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
};

// Headless Chromium driven over the DevTools protocol on a pipe pair (--remote-debugging-pipe:
// the browser reads NUL-terminated JSON commands on fd 3 and answers on fd 4).
class HeadlessChromium {
 public:
  explicit HeadlessChromium(const fs::path& dir) {
    int to_browser[2], from_browser[2];
    if (::pipe2(to_browser, O_CLOEXEC) != 0 || ::pipe2(from_browser, O_CLOEXEC) != 0) return;
    // The child's fds 3 and 4 are dup2 targets: keep the parent's ends off those numbers.
    for (int* fd : {&to_browser[0], &to_browser[1], &from_browser[0], &from_browser[1]}) {
      const int moved = ::fcntl(*fd, F_DUPFD_CLOEXEC, 10);
      ::close(*fd);
      *fd = moved;
    }
    write_fd_ = to_browser[1];
    read_fd_ = from_browser[0];
    fs::create_directories(dir / "home");
    // A private HOME too: Chromium creates ~/.pki and crash-report folders outside the profile.
    std::vector<std::string> env{"HOME=" + (dir / "home").string(), "XDG_CONFIG_HOME=" + (dir / "home").string(),
                                 "XDG_CACHE_HOME=" + (dir / "home").string()};
    for (char** e = environ; *e != nullptr; ++e) {
      const std::string v = *e;
      if (v.rfind("HOME=", 0) != 0 && v.rfind("XDG_CONFIG_HOME=", 0) != 0 && v.rfind("XDG_CACHE_HOME=", 0) != 0)
        env.push_back(v);
    }
    log_ = dir / "chromium.log";
    child_ = std::make_unique<ChildGroup>(
        std::vector<std::string>{kChromium, "--headless", "--no-sandbox", "--disable-gpu",
                                 "--disable-background-networking", "--user-data-dir=" + (dir / "profile").string(),
                                 "--remote-debugging-pipe", "about:blank"},
        log_, std::vector<std::pair<int, int>>{{3, to_browser[0]}, {4, from_browser[1]}}, env);
    ::close(to_browser[0]);
    ::close(from_browser[1]);
  }
  ~HeadlessChromium() {
    if (child_ && child_->started() && write_fd_ >= 0) {
      send("Browser.close", nlohmann::json::object(), "");
      child_->stop(5000ms);
    }
    child_.reset();
    if (write_fd_ >= 0) ::close(write_fd_);
    if (read_fd_ >= 0) ::close(read_fd_);
  }
  HeadlessChromium(const HeadlessChromium&) = delete;
  HeadlessChromium& operator=(const HeadlessChromium&) = delete;

  bool started() const { return child_ && child_->started() && write_fd_ >= 0 && read_fd_ >= 0; }
  std::string log() const { return slurp(log_); }

  // Sends one command and waits (bounded) for its answer; nullopt on timeout, a closed pipe
  // or a protocol error (in `error()`).
  std::optional<nlohmann::json> call(const std::string& method, const nlohmann::json& params,
                                     const std::string& session = "", std::chrono::milliseconds timeout = 15000ms) {
    const int id = send(method, params, session);
    if (id < 0) return std::nullopt;
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      for (std::size_t end; (end = in_.find('\0')) != std::string::npos;) {
        const nlohmann::json message = nlohmann::json::parse(in_.substr(0, end), nullptr, false);
        in_.erase(0, end + 1);
        if (!message.is_object() || !message.contains("id") || message["id"] != id) continue;  // an event
        if (message.contains("error")) {
          error_ = method + ": " + message["error"].dump();
          return std::nullopt;
        }
        return message.value("result", nlohmann::json::object());
      }
      pollfd p{read_fd_, POLLIN, 0};
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (::poll(&p, 1, static_cast<int>(std::max<std::int64_t>(1, left.count()))) <= 0) continue;
      char buffer[65536];
      const ssize_t n = ::read(read_fd_, buffer, sizeof buffer);
      if (n <= 0) {
        error_ = method + ": the browser closed its end of the pipe";
        return std::nullopt;
      }
      in_.append(buffer, static_cast<std::size_t>(n));
    }
    error_ = method + ": no answer within " + std::to_string(timeout.count()) + " ms";
    return std::nullopt;
  }
  // Evaluates `expression` (a JSON.stringify(...) of what the test wants) in the page.
  std::optional<nlohmann::json> evaluate(const std::string& session, const std::string& expression) {
    const auto r = call("Runtime.evaluate",
                        {{"expression", expression}, {"returnByValue", true}, {"awaitPromise", true}}, session);
    if (!r) return std::nullopt;
    if (r->contains("exceptionDetails")) {
      error_ = "page exception: " + (*r)["exceptionDetails"].dump();
      return std::nullopt;
    }
    const nlohmann::json& value = (*r)["result"]["value"];
    if (!value.is_string()) return nlohmann::json();
    return nlohmann::json::parse(value.get<std::string>(), nullptr, false);
  }
  const std::string& error() const { return error_; }

 private:
  int send(const std::string& method, const nlohmann::json& params, const std::string& session) {
    nlohmann::json message = {{"id", ++next_id_}, {"method", method}, {"params", params}};
    if (!session.empty()) message["sessionId"] = session;
    const std::string text = message.dump() + std::string(1, '\0');
    std::size_t done = 0;
    for (int attempts = 0; attempts < 100 && done < text.size(); ++attempts) {
      pollfd p{write_fd_, POLLOUT, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      const ssize_t n = ::write(write_fd_, text.data() + done, text.size() - done);
      if (n <= 0) break;
      done += static_cast<std::size_t>(n);
    }
    if (done < text.size()) {
      error_ = method + ": cannot write to the browser's pipe";
      return -1;
    }
    return next_id_;
  }

  int write_fd_ = -1;
  int read_fd_ = -1;
  int next_id_ = 0;
  std::string in_;
  std::string error_;
  fs::path log_;
  std::unique_ptr<ChildGroup> child_;
};

// ---------------------------------------------------------------- what the daemon published

struct Published {
  double yaw_deg = 0;
  double pitch_deg = 0;
  double roll_deg = 0;
  std::int64_t stamp_realtime_ns = 0;
};

// Takes every attitude sample on the domain in a thread of its own, by cycle.
class AttitudeRecorder {
 public:
  AttitudeRecorder() : thread_([this] { run(); }) {}
  ~AttitudeRecorder() {
    stop_ = true;
    thread_.join();
  }
  AttitudeRecorder(const AttitudeRecorder&) = delete;
  AttitudeRecorder& operator=(const AttitudeRecorder&) = delete;

  std::optional<Published> at(std::uint64_t cycle) const {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = samples_.find(cycle);
    if (it == samples_.end()) return std::nullopt;
    return it->second;
  }
  std::optional<Published> latest() const {
    std::lock_guard<std::mutex> lock(mutex_);
    if (samples_.empty()) return std::nullopt;
    return samples_.rbegin()->second;
  }
  std::size_t count() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return samples_.size();
  }
  std::string error() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return error_;
  }

 private:
  void run() {
    try {
      dds_qos_t* qos = daemon::make_stream_reader_qos(true, 200);  // reliable: miss no cycle
      daemon::DdsReader<imu_fusion_msg_Attitude> reader(&imu_fusion_msg_Attitude_desc,
                                                        daemon::TopicNames{"rt/"}.attitude(), qos, kBrowserDomain);
      dds_delete_qos(qos);
      while (!stop_) {
        const imu_fusion_msg_Attitude* a = reader.take(100ms);
        if (a == nullptr) continue;
        std::lock_guard<std::mutex> lock(mutex_);
        samples_[a->cycle] = {a->yaw_pitch_roll_deg[0], a->yaw_pitch_roll_deg[1], a->yaw_pitch_roll_deg[2],
                              a->stamp_realtime_ns};
      }
    } catch (const std::exception& e) {
      std::lock_guard<std::mutex> lock(mutex_);
      error_ = e.what();
    }
  }

  mutable std::mutex mutex_;
  std::map<std::uint64_t, Published> samples_;
  std::string error_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

void write_binary_file(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

double angle_diff_deg(double a, double b) { return std::remainder(a - b, 360.0); }

// ---------------------------------------------------------------- one page load

struct Shown {
  std::uint64_t cycle = 0;
  double yaw_deg = 0;
  double heading_deg = 0;
  std::int64_t stamp_realtime_ms = 0;
  int distinct_cycles_seen = 0;  // while the page was live
  Rect board, tape;
  std::string png;
};

// In the page: the sample #numbers says was drawn last, and where the canvases are.
const char* const kReadPage = R"JS(JSON.stringify((() => {
  const n = document.getElementById("numbers"), r = id => document.getElementById(id).getBoundingClientRect();
  if (!n) return {loading: document.readyState};  // still loading
  const box = id => [r(id).left, r(id).top, r(id).width, r(id).height].map(v => Math.round(v * devicePixelRatio));
  return {conn: document.getElementById("conn").textContent, drawn: Object.assign({}, n.dataset),
          board: box("board"), tape: box("tape")};
})()))JS";

// Loads `url` in a fresh browser, waits until the page has drawn at least three different
// live samples, freezes it (closes its event stream, lets pending frames draw), then reads
// the drawn sample from the DOM and takes a screenshot of that same state.
void load_page(const fs::path& dir, const std::string& url, Shown& shown) {
  HeadlessChromium browser(dir);
  ASSERT_TRUE(browser.started()) << "cannot start " << kChromium;
  const auto target = browser.call("Target.createTarget", {{"url", url}}, "", 30000ms);
  ASSERT_TRUE(target) << browser.error() << "\n" << browser.log();
  const auto attached = browser.call("Target.attachToTarget", {{"targetId", (*target)["targetId"]}, {"flatten", true}});
  ASSERT_TRUE(attached) << browser.error();
  const std::string session = (*attached)["sessionId"];
  // The layout of docs/images/view.png, whatever the headless window's default size.
  ASSERT_TRUE(browser.call("Emulation.setDeviceMetricsOverride",
                           {{"width", 1200}, {"height", 820}, {"deviceScaleFactor", 1}, {"mobile", false}}, session))
      << browser.error();

  std::uint64_t last_cycle = 0;
  nlohmann::json page;
  for (const auto deadline = Clock::now() + 25s; Clock::now() < deadline && shown.distinct_cycles_seen < 3;) {
    const auto state = browser.evaluate(session, kReadPage);
    ASSERT_TRUE(state) << browser.error();
    page = *state;
    if (page.is_object() && page.contains("drawn") && page["drawn"].contains("cycle")) {
      const std::uint64_t cycle = std::stoull(page["drawn"]["cycle"].get<std::string>());
      if (cycle != last_cycle) ++shown.distinct_cycles_seen;
      last_cycle = cycle;
    }
    std::this_thread::sleep_for(150ms);
  }
  ASSERT_GE(shown.distinct_cycles_seen, 3) << "the page did not draw live attitude samples: " << page.dump() << "\n"
                                           << browser.log();
  ASSERT_TRUE(browser.evaluate(session,
                               "es.close(), new Promise(done => requestAnimationFrame(() => "
                               "requestAnimationFrame(() => done(JSON.stringify(0)))))"))
      << browser.error();
  const auto state = browser.evaluate(session, kReadPage);
  ASSERT_TRUE(state) << browser.error();
  const auto shot = browser.call("Page.captureScreenshot", {{"format", "png"}}, session, 30000ms);
  ASSERT_TRUE(shot) << browser.error();
  const auto after = browser.evaluate(session, kReadPage);
  ASSERT_TRUE(after) << browser.error();
  ASSERT_EQ((*state)["drawn"], (*after)["drawn"]) << "the frozen page drew again during the screenshot";

  const nlohmann::json& drawn = (*state)["drawn"];
  EXPECT_EQ((*state)["conn"], "live");
  shown.cycle = std::stoull(drawn["cycle"].get<std::string>());
  shown.yaw_deg = std::stod(drawn["yawDeg"].get<std::string>());
  shown.heading_deg = std::stod(drawn["headingDeg"].get<std::string>());
  shown.stamp_realtime_ms = std::stoll(drawn["stampRealtimeMs"].get<std::string>());
  const auto rect = [](const nlohmann::json& b) {
    return Rect{b[0].get<int>(), b[1].get<int>(), b[2].get<int>(), b[3].get<int>()};
  };
  shown.board = rect((*state)["board"]);
  shown.tape = rect((*state)["tape"]);
  shown.png = base64_decode((*shot)["data"].get<std::string>());
}

// ---------------------------------------------------------------- the test

class ViewBrowser : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kChromium)) GTEST_SKIP() << kChromium << " is missing (Debian package chromium)";
    imuctl_ = env_or_empty("IMUCTL");
    ASSERT_TRUE(fs::exists(imuctl_)) << "IMUCTL not set or missing";
    dir_ = make_temp_dir("imuctl-view-browser");
    ASSERT_FALSE(dir_.empty());
  }
  void TearDown() override {
    std::error_code ec;
    if (!dir_.empty() && !HasFailure()) fs::remove_all(dir_, ec);
    if (HasFailure()) std::fprintf(stderr, "kept %s (logs, screenshots)\n", dir_.c_str());
  }
  std::string imuctl_;
  fs::path dir_;
};

TEST_F(ViewBrowser, DrawingFollowsThePublishedAttitudeAsTheBoardTurns) {
  // A steady turn about the vertical (10 °/s): the shown yaw only ever moves one way, so the
  // second page cannot catch the board back where the first one saw it, as the random
  // rotation of sim.yaml could (it swings to and fro).
  DaemonProcess daemon(dir_, write_sim_config(dir_, kBrowserDomain),
                       {"sim.motion.kind=spin", "sim.motion.max_rate_dps=10"});
  AttitudeRecorder published;
  for (const auto deadline = Clock::now() + 30s; Clock::now() < deadline && published.count() < 20;)
    std::this_thread::sleep_for(100ms);
  ASSERT_GE(published.count(), 20u) << published.error() << "\n" << daemon.log();

  const fs::path view_out = dir_ / "view.out";
  ChildGroup view({imuctl_, "view", "--port", "0", "--domain", std::to_string(kBrowserDomain), "--duration", "120"},
                  view_out);
  ASSERT_TRUE(view.started());
  std::string url;
  for (const auto deadline = Clock::now() + 15s; Clock::now() < deadline && url.empty();) {
    const std::string text = slurp(view_out);
    if (text.rfind("http://127.0.0.1:", 0) == 0 && text.find('\n') != std::string::npos)
      url = text.substr(0, text.find('\n'));
    else
      std::this_thread::sleep_for(50ms);
  }
  ASSERT_FALSE(url.empty()) << slurp(view_out);

  Shown first, second;
  fs::create_directories(dir_ / "browser1");
  load_page(dir_ / "browser1", url, first);
  if (HasFatalFailure()) return;
  // The second load once the board has turned on by at least 5 degrees of yaw.
  for (const auto deadline = Clock::now() + 20s; Clock::now() < deadline;) {
    const auto now = published.latest();
    if (now && std::abs(angle_diff_deg(now->yaw_deg, first.yaw_deg)) > 5.0) break;
    std::this_thread::sleep_for(100ms);
  }
  fs::create_directories(dir_ / "browser2");
  load_page(dir_ / "browser2", url, second);
  if (HasFatalFailure()) return;

  for (const Shown* s : {&first, &second}) {
    // What the page drew is what the daemon published for that cycle.
    const auto p = published.at(s->cycle);
    ASSERT_TRUE(p) << "the page drew cycle " << s->cycle << ", which the test did not see published";
    EXPECT_NEAR(angle_diff_deg(s->yaw_deg, p->yaw_deg), 0.0, 1e-3) << "cycle " << s->cycle;
    EXPECT_NEAR(static_cast<double>(s->stamp_realtime_ms), static_cast<double>(p->stamp_realtime_ns) / 1e6, 1.0);
    // ENU world: the tape's compass heading is 90 deg - yaw.
    EXPECT_NEAR(angle_diff_deg(s->heading_deg, 90.0 - p->yaw_deg), 0.0, 1e-3);
  }
  EXPECT_GT(second.cycle, first.cycle);
  EXPECT_GT(std::abs(angle_diff_deg(second.yaw_deg, first.yaw_deg)), 2.0) << "the shown yaw did not change";

  std::string why1, why2;
  const auto png1 = decode_png(first.png, why1), png2 = decode_png(second.png, why2);
  ASSERT_TRUE(png1) << "first screenshot: " << why1;
  ASSERT_TRUE(png2) << "second screenshot: " << why2;
  write_binary_file(dir_ / "view-1.png", first.png);
  write_binary_file(dir_ / "view-2.png", second.png);
  EXPECT_EQ(png1->width, png2->width);
  EXPECT_EQ(png1->height, png2->height);
  EXPECT_GT(first.board.width, 300);
  EXPECT_EQ(first.board.x, second.board.x);  // the same layout: a pixel difference is the drawing
  EXPECT_EQ(first.board.y, second.board.y);
  // The board turned by over 5 degrees: a good part of the 3D drawing moved, and the tape scrolled.
  const int board_diff = differing_pixels(*png1, *png2, first.board);
  const int tape_diff = differing_pixels(*png1, *png2, first.tape);
  const int board_area = first.board.width * first.board.height;
  EXPECT_GT(board_diff, board_area / 200) << "of " << board_area << " board pixels";
  EXPECT_GT(tape_diff, 100);
  std::printf("shown yaw %.2f deg (cycle %llu) then %.2f deg (cycle %llu); pixels changed: board %d of %d, tape %d\n",
              first.yaw_deg, static_cast<unsigned long long>(first.cycle), second.yaw_deg,
              static_cast<unsigned long long>(second.cycle), board_diff, board_area, tape_diff);
  if (const std::string keep = env_or_empty("IMU_VIEW_SCREENSHOT"); !keep.empty())
    write_binary_file(keep, second.png);  // to refresh docs/images/view.png by hand
}

}  // namespace
}  // namespace imu::tools
