// Renders a PNG with Debian's gnuplot (gnuplot-nox: pngcairo terminal, png as a fallback).
// The script and its data files live in a work directory (kept when the caller names one, so
// a test or a curious engineer can read exactly what was plotted); the PNG is written to a
// temporary name beside the output and renamed over it, so it is never seen half-written.
#pragma once

#include <string>

namespace imu::tools {

struct PlotFiles {
  std::string work_dir;  // where the .dat and .gp files go
  bool keep = false;     // false: work_dir is a temporary directory, removed afterwards
};

// Creates `keep_dir` (when not empty) or a temporary directory. Throws std::runtime_error.
PlotFiles make_plot_dir(const std::string& keep_dir);
void remove_plot_dir(const PlotFiles& files);

// Writes `text` to work_dir/name; returns the full path. Throws std::runtime_error.
std::string write_plot_file(const PlotFiles& files, const std::string& name, const std::string& text);

// Runs gnuplot on `body` (everything after the terminal and output lines) for an image of
// width x height pixels at `output_png`. Returns "" or the reason it failed (gnuplot missing,
// its error output, the PNG not written).
std::string render_png(const PlotFiles& files, const std::string& body, const std::string& output_png, int width,
                       int height);

// A number for a gnuplot data file (NaN: the gnuplot missing value "NaN").
std::string gp_number(double v);

}  // namespace imu::tools
