#include "tools/imuctl/view_page.hpp"

namespace imu::tools {

// The page is tools/imuctl/view_page.html, compiled in as bytes (tools/imuctl/view_page.cmake).
// Events (see view_command.cpp): `attitude` {q:[w,x,y,z], ypr_deg:[yaw,pitch,roll],
// world_frame, flags, sensors_used_mask, reset_counter, cycle, stamp_realtime_ns}; `health` {state, rate_hz, overruns,
// sensors:[{name,state,samples,read_errors,rejections}]}.
namespace {
constexpr unsigned char kViewPageBytes[] = {
#include "view_page_bytes.inc"
};
}  // namespace

const char* view_page_html() { return reinterpret_cast<const char*>(kViewPageBytes); }

}  // namespace imu::tools
