// Small checks shared by the tests: whole-file text I/O, bit-exact image comparison, the
// message of an expected exception, and the CLI's one-line errors.
#pragma once

#include <cstring>
#include <exception>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "test_helpers.hpp"

namespace tomofluid::testing {

inline std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

// Same size, same type, same bytes in every row.
inline bool BitExact(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  for (int y = 0; y < a.rows; ++y)
    if (std::memcmp(a.ptr(y), b.ptr(y), a.cols * a.elemSize()) != 0) return false;
  return true;
}

// The message of the std::exception f() throws, or "(no exception)".
template <typename F>
std::string ErrorOf(F f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no exception)";
}

// Bad input from the CLI: a non-zero exit and exactly one line "tomofluid: error: ..." that
// mentions `needle` (the file, usually).
inline void ExpectOneLineError(const CommandResult& r, const std::string& needle) {
  EXPECT_NE(r.exit_code, 0) << r.output;
  std::istringstream lines(r.output);
  std::string line, error_line;
  int error_lines = 0;
  while (std::getline(lines, line))
    if (line.rfind("tomofluid: error:", 0) == 0) {
      ++error_lines;
      error_line = line;
    }
  EXPECT_EQ(error_lines, 1) << r.output;
  EXPECT_NE(error_line.find(needle), std::string::npos)
      << "error line should mention '" << needle << "': " << error_line;
}

}  // namespace tomofluid::testing
