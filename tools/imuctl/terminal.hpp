// Output conventions shared by imuctl's subcommands: progress and colour only where a person
// is looking (a terminal), never in what a script reads.
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <string_view>

namespace imu::tools {

inline bool is_terminal(int fd) { return ::isatty(fd) == 1; }

// Colours only on a terminal, and never when NO_COLOR is set to anything (no-color.org) or
// the terminal says it cannot show them.
inline bool colour_allowed(int fd) {
  const char* no_colour = std::getenv("NO_COLOR");
  if (no_colour != nullptr && no_colour[0] != '\0') return false;
  const char* term = std::getenv("TERM");
  if (term != nullptr && std::string_view(term) == "dumb") return false;
  return is_terminal(fd);
}

}  // namespace imu::tools
