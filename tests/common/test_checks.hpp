// Small checks shared by the tests: whole-file text I/O, bit-exact image comparison, and the
// message of an expected exception.
#pragma once

#include <cstring>
#include <exception>
#include <fstream>
#include <iterator>
#include <string>

#include <opencv2/core.hpp>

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

}  // namespace tomofluid::testing
