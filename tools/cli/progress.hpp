// A progress line for long steps: percent, rate and ETA. On a terminal it redraws one line;
// otherwise (logs, CI) it prints a line at every 10 % so logs stay short. Silent with -q.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

#include <spdlog/spdlog.h>
#include <unistd.h>

namespace tomofluid::cli {

class ProgressLine {
 public:
  ProgressLine(std::string label, std::string unit)
      : label_(std::move(label)), unit_(std::move(unit)), start_(Clock::now()),
        tty_(isatty(fileno(stderr))) {}
  ~ProgressLine() {
    if (tty_ && drawn_) std::fputc('\n', stderr);
  }

  // Silent when logging is quieter than info (-q).
  void Update(int done, int total) {
    if (total <= 0 || spdlog::get_level() > spdlog::level::info) return;
    const double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
    const int percent = int(100.0 * done / total);
    if (!tty_ && percent / 10 == last_decile_ && done != total) return;
    last_decile_ = percent / 10;
    const double rate = elapsed > 0 ? done / elapsed : 0.0;
    const double eta = rate > 0 ? (total - done) / rate : 0.0;
    std::fprintf(stderr, "%s%s %3d%% %d/%d  %.2f %s/s  ETA %s%s", tty_ ? "\r" : "",
                 label_.c_str(), percent, done, total, rate, unit_.c_str(),
                 FormatSeconds(eta).c_str(), tty_ ? "   " : "\n");
    std::fflush(stderr);
    drawn_ = true;
  }

 private:
  using Clock = std::chrono::steady_clock;
  static std::string FormatSeconds(double s) {
    const int total = int(s + 0.5);
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%d:%02d", total / 60, total % 60);
    return buf;
  }
  std::string label_, unit_;
  Clock::time_point start_;
  bool tty_;
  bool drawn_ = false;
  int last_decile_ = -1;
};

}  // namespace tomofluid::cli
