#include "terminal_progress.hpp"

#include <unistd.h>

#include <csignal>
#include <cstdio>

namespace rmorph::cli {

TerminalProgress::TerminalProgress() : enabled_(::isatty(::fileno(stderr)) != 0) {}
TerminalProgress::~TerminalProgress() { finish(); }

void TerminalProgress::report(std::string_view phase, double fraction, std::string_view message) {
  if (!enabled_) return;
  const int permille = static_cast<int>(fraction * 1000.0);
  if (permille == last_permille_ && phase == last_phase_) return;
  last_permille_ = permille;
  last_phase_ = std::string(phase);
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(fraction * kWidth);
  std::string bar(static_cast<std::size_t>(filled), '#');
  bar.resize(kWidth, '.');
  std::fprintf(stderr, "\r%-12.*s [%s] %5.1f%% %.*s\x1b[K", static_cast<int>(phase.size()), phase.data(), bar.c_str(),
               fraction * 100.0, static_cast<int>(message.size()), message.data());
  std::fflush(stderr);
  drawn_ = true;
}

void TerminalProgress::finish() {
  if (drawn_) std::fputc('\n', stderr);
  drawn_ = false;
}

namespace {
CancelToken* g_token = nullptr;
extern "C" void on_sigint(int) {
  if (g_token != nullptr) g_token->cancel();
  std::signal(SIGINT, SIG_DFL);
}
}  // namespace

void cancel_on_interrupt(CancelToken* token) {
  g_token = token;
  std::signal(SIGINT, on_sigint);
}

}  // namespace rmorph::cli
