// Checks of volumes written from their definitions, not by the library's functions (so that a
// test compares the library with an independent evaluation).
#pragma once

#include <cmath>
#include <vector>

#include "tomofluid/recon/volume.hpp"

namespace tomofluid::testing {

// Total variation sum_p |grad f(p)|: isotropic, forward differences, no difference past the
// last voxel of an axis. f holds `stride` values a voxel; component `offset` is used.
inline double IsotropicTv(const recon::Grid& g, const std::vector<float>& f, int stride = 1,
                          int offset = 0) {
  auto at = [&](int ix, int iy, int iz) { return double(f[stride * g.Index(ix, iy, iz) + offset]); };
  double tv = 0.0;
  for (int iz = 0; iz < g.nz; ++iz)
    for (int iy = 0; iy < g.ny; ++iy)
      for (int ix = 0; ix < g.nx; ++ix) {
        const double c = at(ix, iy, iz);
        const double dx = ix + 1 < g.nx ? at(ix + 1, iy, iz) - c : 0.0;
        const double dy = iy + 1 < g.ny ? at(ix, iy + 1, iz) - c : 0.0;
        const double dz = iz + 1 < g.nz ? at(ix, iy, iz + 1) - c : 0.0;
        tv += std::sqrt(dx * dx + dy * dy + dz * dz);
      }
  return tv;
}

}  // namespace tomofluid::testing
