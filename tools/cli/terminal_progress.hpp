// A progress bar on the terminal (stderr), drawn only when stderr is a terminal.
#pragma once

#include <chrono>
#include <string>

#include "rmorph/common/progress.hpp"

namespace rmorph::cli {

class TerminalProgress final : public ProgressSink {
 public:
  TerminalProgress();
  ~TerminalProgress() override;
  void report(std::string_view phase, double fraction, std::string_view message) override;
  /// Ends the bar's line (called by the destructor too).
  void finish();

 private:
  bool enabled_;
  bool drawn_ = false;
  int last_permille_ = -1;
  std::string last_phase_;
};

/// Installs a SIGINT handler that cancels `token` (first Ctrl-C) and restores the default (a second
/// Ctrl-C kills).
void cancel_on_interrupt(CancelToken* token);

}  // namespace rmorph::cli
