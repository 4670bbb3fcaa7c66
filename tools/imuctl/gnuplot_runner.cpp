#include "tools/imuctl/gnuplot_runner.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "daemon/calibration_store.hpp"

extern char** environ;

namespace imu::tools {

namespace fs = std::filesystem;

PlotFiles make_plot_dir(const std::string& keep_dir) {
  PlotFiles f;
  if (!keep_dir.empty()) {
    std::error_code ec;
    fs::create_directories(keep_dir, ec);
    if (ec) throw std::runtime_error("cannot create " + keep_dir + ": " + ec.message());
    f.work_dir = keep_dir;
    f.keep = true;
    return f;
  }
  std::string tmpl = (fs::temp_directory_path() / "imuctl-plot-XXXXXX").string();
  if (::mkdtemp(tmpl.data()) == nullptr)
    throw std::runtime_error(std::string("cannot create a temporary directory: ") + std::strerror(errno));
  f.work_dir = tmpl;
  return f;
}

void remove_plot_dir(const PlotFiles& files) {
  if (files.keep || files.work_dir.empty()) return;
  std::error_code ec;
  fs::remove_all(files.work_dir, ec);
}

std::string write_plot_file(const PlotFiles& files, const std::string& name, const std::string& text) {
  const std::string path = (fs::path(files.work_dir) / name).string();
  const std::string error = daemon::write_file_atomically(path, text);
  if (!error.empty()) throw std::runtime_error(error);
  return path;
}

std::string gp_number(double v) {
  if (!std::isfinite(v)) return "NaN";
  char b[40];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

namespace {

// Runs `gnuplot script` with stdout and stderr into log_path; returns the exit status or -1
// with errno set when it could not be started.
int run_gnuplot(const std::string& script, const std::string& log_path) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::string program = "gnuplot";
  std::string arg = script;
  char* argv[] = {program.data(), arg.data(), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, "gnuplot", &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    errno = rc;
    return -1;
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

}  // namespace

std::string render_png(const PlotFiles& files, const std::string& body, const std::string& output_png, int width,
                       int height) {
  const fs::path out(output_png);
  const std::string temp = (out.parent_path().empty() ? fs::path(".") : out.parent_path()).string() + "/." +
                           out.filename().string() + ".tmp-" + std::to_string(::getpid());
  const std::string log = (fs::path(files.work_dir) / "gnuplot.log").string();
  std::string status_text;
  for (const char* terminal : {"pngcairo enhanced font 'DejaVu Sans,11'", "png"}) {
    std::ostringstream script;
    script << "set terminal " << terminal << " size " << width << "," << height << "\n"
           << "set output " << quoted(temp) << "\n"
           << "set datafile missing 'NaN'\n"
           << body << "\nunset output\n";
    std::string script_path;
    try {
      script_path = write_plot_file(files, "plot.gp", script.str());
    } catch (const std::exception& e) {
      return e.what();
    }
    const int rc = run_gnuplot(script_path, log);
    if (rc < 0) {
      return std::string("cannot run gnuplot (") + std::strerror(errno) +
             "); install it with: apt-get install gnuplot-nox";
    }
    const std::string messages = slurp(log);
    if (rc == 0 && fs::exists(temp) && fs::file_size(temp) > 0) {
      // Make the image durable before it replaces the old one.
      const int fd = ::open(temp.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd >= 0) {
        ::fsync(fd);
        ::close(fd);
      }
      std::error_code ec;
      fs::rename(temp, out, ec);
      if (ec) {
        fs::remove(temp, ec);
        return "cannot rename the image to " + output_png + ": " + ec.message();
      }
      return "";
    }
    std::error_code ec;
    fs::remove(temp, ec);
    status_text = "gnuplot failed (status " + std::to_string(rc) + "): " + messages;
    // pngcairo missing in this gnuplot build: try the plain png terminal once.
    if (messages.find("unknown or ambiguous terminal") == std::string::npos) break;
  }
  while (!status_text.empty() && (status_text.back() == '\n' || status_text.back() == ' ')) status_text.pop_back();
  return status_text;
}

}  // namespace imu::tools
