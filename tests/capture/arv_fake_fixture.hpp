// The fixture parts shared by the tests that run Aravis's `arv-fake-gv-camera-0.8` (a real GigE
// Vision camera served on a loopback address): finding the program, the cross-process lock that
// keeps two test processes (or two worktrees' test runs) off the same GVCP port, the fake's
// process, the fixture base class that ties them together, and the check of its test pattern.
//
// The fake draws a diagonal ramp: pixel (x, y) of internal frame n is ((x + y + n) % 255) * s,
// s = 1 + gain + log10(exposure_us / 10000), i.e. s = 1 at its default exposure and gain. So a
// frame is fully known from its pixel (0, 0), and consecutive frames step that value by 1
// (mod 255).
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "test_helpers.hpp"
#include "tomofluid/capture/camera.hpp"

namespace tomofluid::capture::fake_gv {

using Clock = std::chrono::steady_clock;

inline constexpr const char* kFakeProgram = "arv-fake-gv-camera-0.8";
// A loaded 2-core machine can take seconds to start a process and answer GVCP.
inline constexpr auto kAnswerTimeout = std::chrono::seconds(20);

inline std::string FindInPath(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::string p = path ? path : "/usr/bin:/bin";
  size_t start = 0;
  while (start <= p.size()) {
    const size_t end = p.find(':', start);
    const std::string dir = p.substr(start, end == std::string::npos ? std::string::npos : end - start);
    const std::string candidate = (dir.empty() ? "." : dir) + "/" + name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return {};
}

// Starts `args` (args[0] the program's path) as a child process with stdout and stderr to
// `log_path`; its pid, or -1 if fork failed. The child dies with the test process, even one
// that crashed before its destructors ran: a child left behind (a fake holding its address, a
// recorder) breaks the tests after it.
inline pid_t SpawnLogged(std::vector<std::string> args, const std::string& log_path) {
  // Everything the child needs is built before fork: after fork in a threaded process only
  // async-signal-safe calls are allowed (no allocation).
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);  // the parent died before prctl
    const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

// Every test here binds GigE Vision's port 3956 on a loopback address: serialize them across
// processes (ctest -j) with a lock file.
class CrossProcessLock {
 public:
  bool Acquire(std::chrono::seconds timeout) {
    fd_ = ::open("/tmp/tomofluid_test_arv_fake.lock", O_RDWR | O_CREAT | O_CLOEXEC, 0666);
    if (fd_ < 0) return false;
    const auto deadline = Clock::now() + timeout;
    while (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      if (Clock::now() > deadline) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return true;
  }
  ~CrossProcessLock() {
    if (fd_ >= 0) ::close(fd_);  // closing releases the lock
  }

 private:
  int fd_ = -1;
};

// One arv-fake-gv-camera process, always killed by the destructor (we only kill our own pid).
class FakeGvCamera {
 public:
  FakeGvCamera() = default;
  FakeGvCamera(const FakeGvCamera&) = delete;
  ~FakeGvCamera() { Kill(); }

  // Starts the program on `address`; "" on success, else why not.
  // `extra` is appended to the command line (e.g. {"-r", "20"}: lose 2 % of GVSP packets).
  std::string Start(const std::string& program, const std::string& address,
                    const std::string& serial, const std::string& log_path,
                    const std::vector<std::string>& extra = {}) {
    address_ = address;
    log_path_ = log_path;
    std::vector<std::string> args = {program, "-i", address, "-s", serial};
    args.insert(args.end(), extra.begin(), extra.end());
    pid_ = SpawnLogged(std::move(args), log_path);
    if (pid_ < 0) return "fork failed";
    return {};
  }

  // Opens the camera, retrying until the fake answers (bounded). nullptr + *why on failure.
  std::unique_ptr<Camera> WaitAndOpen(std::string* why) {
    const auto deadline = Clock::now() + kAnswerTimeout;
    std::string last;
    while (Clock::now() < deadline) {
      int status = 0;
      if (pid_ > 0 && ::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        *why = "the fake camera exited early; its log: " + ReadLog();
        return nullptr;
      }
      try {
        return OpenCamera(address_);
      } catch (const std::exception& e) {
        last = e.what();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    *why = "no answer within the timeout: " + last + "; log: " + ReadLog();
    return nullptr;
  }

  // SIGTERM (then SIGKILL after 3 s); Kill(SIGKILL) makes the camera vanish at once.
  void Kill(int signal = SIGTERM) {
    if (pid_ <= 0) return;
    ::kill(pid_, signal);
    const auto deadline = Clock::now() + std::chrono::seconds(3);
    int status = 0;
    while (::waitpid(pid_, &status, WNOHANG) == 0) {
      if (Clock::now() > deadline) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    pid_ = -1;
  }

 private:
  std::string ReadLog() const {
    const CommandResult r = tomofluid::testing::RunCommand("tail -c 2000 '" + log_path_ + "'");
    return r.output;
  }
  using CommandResult = tomofluid::testing::CommandResult;
  pid_t pid_ = -1;

 public:
  pid_t pid() const { return pid_; }

 private:
  std::string address_;
  std::string log_path_;
};

// The fixture of every test that runs the fake program: skips (with the reason) without Aravis
// or the program, holds the cross-process lock, starts fakes and always kills them, and adds
// loopback addresses for second cameras (removed afterwards). `tag` names the temporary folder;
// `lock_timeout` is how long to wait for other fake-camera tests (other worktrees' included).
class FakeCameraTest : public ::testing::Test {
 protected:
  FakeCameraTest(std::string tag, std::chrono::seconds lock_timeout)
      : tag_(std::move(tag)), lock_timeout_(lock_timeout) {}

  void SetUp() override {
#ifndef TOMOFLUID_WITH_ARAVIS
    GTEST_SKIP() << "built without TOMOFLUID_WITH_ARAVIS";
#endif
    program_ = FindInPath(kFakeProgram);
    if (program_.empty())
      GTEST_SKIP() << kFakeProgram << " not in PATH (Debian package aravis-tools)";
    tmp_ = std::make_unique<tomofluid::testing::TempDir>(tag_);
    ASSERT_TRUE(lock_.Acquire(lock_timeout_)) << "could not lock the fake camera port";
  }
  void TearDown() override {
    fakes_.clear();  // kills every process we started
    for (const std::string& a : added_addresses_)
      tomofluid::testing::RunCommand("ip addr del " + a + "/8 dev lo 2>&1");
  }

  // Starts a fake on `address` (`extra`: more arguments, e.g. {"-r", "20"}) and opens it;
  // nullptr (the test failed) if it does not answer.
  std::unique_ptr<Camera> StartFake(const std::string& address, const std::string& serial,
                                    const std::vector<std::string>& extra = {}) {
    fakes_.push_back(std::make_unique<FakeGvCamera>());
    const std::string err = fakes_.back()->Start(program_, address, serial,
                                                 *tmp_ / ("fake_" + serial + ".log"), extra);
    EXPECT_TRUE(err.empty()) << err;
    if (!err.empty()) return nullptr;
    std::string why;
    std::unique_ptr<Camera> cam = fakes_.back()->WaitAndOpen(&why);
    EXPECT_TRUE(cam) << "camera '" << address << "': " << why;
    return cam;
  }

  // Makes sure lo has `address` (added for the test if missing); false and *why if it cannot.
  bool HaveLoopbackAddress(const std::string& address, std::string* why) {
    const auto have = tomofluid::testing::RunCommand("ip -4 addr show dev lo 2>&1");
    if (have.output.find(address + "/") != std::string::npos) return true;
    const auto add = tomofluid::testing::RunCommand("ip addr add " + address + "/8 dev lo 2>&1");
    if (add.exit_code != 0) {
      *why = "cannot add " + address + " to lo (needs root): " + add.output;
      return false;
    }
    added_addresses_.push_back(address);
    return true;
  }

  std::string program_;
  std::unique_ptr<tomofluid::testing::TempDir> tmp_;
  std::vector<std::unique_ptr<FakeGvCamera>> fakes_;

 private:
  std::string tag_;
  std::chrono::seconds lock_timeout_;
  CrossProcessLock lock_;
  std::vector<std::string> added_addresses_;
};

// Checks the fake's ramp on an 8-bit image; returns its phase (pixel (0,0)) or -1 (and a
// message) if any pixel disagrees.
inline int RampPhase(const cv::Mat& img, std::string* why) {
  if (img.empty() || img.type() != CV_8UC1) {
    *why = "not an 8-bit image";
    return -1;
  }
  const int k = img.at<uint8_t>(0, 0);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const int expected = (x + y + k) % 255;
      if (img.at<uint8_t>(y, x) != expected) {
        *why = "pixel (" + std::to_string(x) + ", " + std::to_string(y) + ") = " +
               std::to_string(img.at<uint8_t>(y, x)) + ", expected " + std::to_string(expected);
        return -1;
      }
    }
  return k;
}

}  // namespace tomofluid::capture::fake_gv
