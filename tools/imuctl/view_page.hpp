// The single self-contained page `imuctl view` serves (tools/imuctl/view_page.html, compiled
// in at build time): inline CSS and JavaScript, canvas drawing only, no external script, font
// or image, no absolute URL (it subscribes to the relative `events` Server-Sent Events stream).
#pragma once

namespace imu::tools {
const char* view_page_html();  // NUL-terminated
}
