// A whole file as text, with the one-line error the capture module gives (also read by recon's
// progress records).
#pragma once

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace tomofluid::capture::detail {

// The bytes of path; std::runtime_error "<path>: cannot be read (<strerror>)" if it cannot be
// opened.
inline std::string ReadFileText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw std::runtime_error(fmt::format("{}: cannot be read ({})", path, std::strerror(errno)));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace tomofluid::capture::detail
