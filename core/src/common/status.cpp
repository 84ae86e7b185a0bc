// Status and progress helpers (no paper; see DESIGN.md §4 for the error and progress conventions).
#include "rmorph/common/status.hpp"

#include <algorithm>

#include "rmorph/common/progress.hpp"

namespace rmorph {

const char* status_code_name(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return "ok";
    case StatusCode::kInvalidArgument: return "invalid argument";
    case StatusCode::kInvalidData: return "invalid data";
    case StatusCode::kNotFound: return "not found";
    case StatusCode::kIoError: return "i/o error";
    case StatusCode::kUnsupported: return "unsupported";
    case StatusCode::kCancelled: return "cancelled";
    case StatusCode::kInternal: return "internal error";
  }
  return "unknown";
}

Status Status::with_context(const std::string& prefix) const {
  if (ok() || prefix.empty()) return *this;
  return {code_, prefix + ": " + message_};
}

void report_progress(ProgressSink* sink, std::string_view phase, double fraction,
                     std::string_view message) {
  if (sink == nullptr) return;
  sink->report(phase, std::clamp(fraction, 0.0, 1.0), message);
}

}  // namespace rmorph
