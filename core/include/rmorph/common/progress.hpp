// Progress reporting and cancellation: the contract every long-running algorithm of rmorph follows.
//
// Contract (DESIGN.md §4):
//  - An algorithm reports with `ProgressSink::report(phase, fraction, message)`; `fraction` is in [0, 1]
//    and non-decreasing within one phase. Reports are cheap to ignore: a null sink pointer is allowed.
//  - An algorithm checks `CancelToken::cancelled()` between steps (never inside a tight inner loop) and
//    returns `cancelled()` Status, leaving its outputs untouched, when it is set.
//  - A CancelToken is sticky: once cancelled it stays cancelled. It may be set from another thread or
//    from a signal handler (it is a lock-free atomic flag).
// In single-threaded wasm no cancel can arrive during a call, so the page steps work from JS and
// terminates the worker as the hard stop (TOOLCHAIN.md trap 8).
#pragma once

#include <atomic>
#include <functional>
#include <string>
#include <string_view>

namespace rmorph {

/// Receives progress reports. Implementations: the CLI's terminal bar, the web worker's postMessage.
class ProgressSink {
 public:
  virtual ~ProgressSink() = default;
  /// `phase`: short name of the current stage ("pca", "reading"); `fraction` in [0, 1]; `message` may be
  /// empty.
  virtual void report(std::string_view phase, double fraction, std::string_view message) = 0;
};

/// A ProgressSink calling a function; handy in tests and bindings.
class CallbackProgress final : public ProgressSink {
 public:
  using Fn = std::function<void(std::string_view, double, std::string_view)>;
  explicit CallbackProgress(Fn fn) : fn_(std::move(fn)) {}
  void report(std::string_view phase, double fraction, std::string_view message) override {
    if (fn_) fn_(phase, fraction, message);
  }

 private:
  Fn fn_;
};

/// Reports to `sink` if it is not null; clamps `fraction` to [0, 1].
void report_progress(ProgressSink* sink, std::string_view phase, double fraction,
                     std::string_view message = {});

/// A sticky, thread- and signal-safe cancellation flag.
class CancelToken {
 public:
  void cancel() { flag_.store(true, std::memory_order_relaxed); }
  [[nodiscard]] bool cancelled() const { return flag_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> flag_{false};
};
static_assert(std::atomic<bool>::is_always_lock_free, "CancelToken must be usable from a signal handler");

/// True when `token` is not null and cancelled.
inline bool is_cancelled(const CancelToken* token) { return token != nullptr && token->cancelled(); }

}  // namespace rmorph
