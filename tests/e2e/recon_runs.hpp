// What the end-to-end tests of `tomofluid recon` runs share: the build's mpirun and the
// comparison of two runs' volumes.
#pragma once

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "tomofluid/recon/volume_io.hpp"
#include "tomofluid/recon/volume_sequence.hpp"

namespace tomofluid::testing {

#ifdef TOMOFLUID_MPIEXEC
inline const std::string kMpirun = TOMOFLUID_MPIEXEC;
#else
inline const std::string kMpirun;  // a build without MPI
#endif

// Every frame's density (and with `velocity` velocity) .npy of recon outputs a and b are equal,
// value for value (`name`: what a failure names for b).
inline void ExpectSameVolumes(const std::string& a, const std::string& b, int frames,
                              bool velocity, const std::string& name) {
  for (int f = 0; f < frames; ++f) {
    EXPECT_EQ(recon::ReadNpy(recon::VolumeSequence::DensityPath(a, f)).data,
              recon::ReadNpy(recon::VolumeSequence::DensityPath(b, f)).data)
        << name << ": density of frame " << f;
    if (velocity) {
      EXPECT_EQ(recon::ReadNpyVector(recon::VolumeSequence::VelocityPath(a, f)).data,
                recon::ReadNpyVector(recon::VolumeSequence::VelocityPath(b, f)).data)
          << name << ": velocity of frame " << f;
    }
  }
}

// No window's shared per-frame solves (progress/shared_W/) are left in recon output `dir`: each
// is removed once its window is recorded, and a resume removes those a kill left behind.
inline void ExpectNoSharedSolvesLeft(const std::string& dir) {
  for (const auto& e : std::filesystem::directory_iterator(dir + "/progress"))
    EXPECT_EQ(e.path().filename().string().rfind("shared_", 0), std::string::npos) << e.path();
}

}  // namespace tomofluid::testing
