// .npy and .vdb output: bit-exact round trips, numpy's own reading of our files, one-line
// errors naming the file, and the VDB transform placing voxel centres where the Grid says.
#include "tomofluid/recon/volume_io.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#if TOMOFLUID_WITH_OPENVDB
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#endif

#include "test_helpers.hpp"

namespace tomofluid::recon {
namespace {

using tomofluid::testing::RunCommand;
using tomofluid::testing::TempDir;
namespace fs = std::filesystem;

Grid MakeGrid(int nx, int ny, int nz, double voxel_size_m = 0.004,
              Eigen::Vector3d origin_m = Eigen::Vector3d(-0.05, 0.01, -0.03)) {
  Grid g;
  g.nx = nx;
  g.ny = ny;
  g.nz = nz;
  g.voxel_size_m = voxel_size_m;
  g.origin_m = origin_m;
  return g;
}

// Values that exercise every float bit pattern class a reconstruction produces (signed, tiny,
// huge), so a lossy conversion anywhere shows.
Volume RandomVolume(const Grid& g, uint32_t seed) {
  std::mt19937 rng(seed);
  Volume v(g);
  for (float& x : v.data)
    x = std::ldexp(float(rng()) / 4294967296.0f, int(rng() % 60) - 30) * ((rng() & 1) ? 1 : -1);
  return v;
}

bool SameBits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

template <typename F>
void ExpectErrorContaining(F f, const std::vector<std::string>& needles) {
  try {
    f();
    ADD_FAILURE() << "no exception";
  } catch (const std::exception& e) {
    const std::string msg = e.what();
    for (const std::string& n : needles)
      EXPECT_NE(msg.find(n), std::string::npos) << "message: " << msg << "\nmissing: " << n;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "not one line: " << msg;
  }
}

TEST(VolumeIo, NpyRoundTripIsBitExact) {
  TempDir tmp("npy");
  const Grid g = MakeGrid(7, 5, 3);
  const Volume v = RandomVolume(g, 1);
  WriteNpy(tmp / "d.npy", v);
  // Header: magic, version 1.0, data 64-byte aligned, numpy's dict text.
  const std::string bytes = ReadBytes(tmp / "d.npy");
  ASSERT_GE(bytes.size(), 10u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x93NUMPY\x01\x00", 8));
  const size_t header_len = uint8_t(bytes[8]) | (size_t(uint8_t(bytes[9])) << 8);
  EXPECT_EQ((10 + header_len) % 64, 0u);
  EXPECT_EQ(bytes.size(), 10 + header_len + 4 * g.size());
  const std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (3, 5, 7), }";
  EXPECT_EQ(bytes.substr(10, dict.size()), dict);
  EXPECT_EQ(bytes[10 + header_len - 1], '\n');

  const Volume r = ReadNpy(tmp / "d.npy");
  EXPECT_EQ(r.grid.nx, 7);
  EXPECT_EQ(r.grid.ny, 5);
  EXPECT_EQ(r.grid.nz, 3);
  EXPECT_EQ(r.grid.voxel_size_m, 1.0);
  EXPECT_EQ(r.grid.origin_m, Eigen::Vector3d::Zero());
  EXPECT_TRUE(SameBits(r.data, v.data));
  const Volume rg = ReadNpy(tmp / "d.npy", g);
  EXPECT_TRUE(rg.grid == g);
  EXPECT_TRUE(SameBits(rg.data, v.data));
  ExpectErrorContaining([&] { ReadNpy(tmp / "d.npy", MakeGrid(7, 5, 4)); },
                        {tmp / "d.npy", "(3, 5, 7)", "expected (4, 5, 7)"});

  VectorVolume u(g);
  for (size_t i = 0; i < u.data.size(); ++i) u.data[i] = float(i) * 0.25f - 7.0f;
  WriteNpy(tmp / "u.npy", u);
  const VectorVolume ru = ReadNpyVector(tmp / "u.npy", g);
  EXPECT_TRUE(SameBits(ru.data, u.data));
  ExpectErrorContaining([&] { ReadNpy(tmp / "u.npy"); }, {tmp / "u.npy", "(3, 5, 7, 3)"});
  ExpectErrorContaining([&] { ReadNpyVector(tmp / "d.npy"); }, {tmp / "d.npy", "(3, 5, 7)"});

  cv::Mat img(4, 6, CV_32FC1);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 6; ++x) img.at<float>(y, x) = float(10 * y + x);
  WriteNpyImage(tmp / "i.npy", img);
  const cv::Mat ri = ReadNpyImage(tmp / "i.npy");
  ASSERT_EQ(ri.size(), img.size());
  EXPECT_EQ(cv::norm(ri, img, cv::NORM_INF), 0.0);
  // A non-continuous ROI is written as its own rows.
  WriteNpyImage(tmp / "roi.npy", img(cv::Rect(1, 1, 3, 2)));
  EXPECT_EQ(ReadNpyImage(tmp / "roi.npy").at<float>(1, 2), 23.0f);
}

TEST(VolumeIo, NumpyReadsOurFilesAndWeReadNumpys) {
  if (RunCommand("/usr/bin/python3 -c 'import numpy'").exit_code != 0)
    GTEST_SKIP() << "/usr/bin/python3 has no numpy";
  TempDir tmp("npy");
  const Grid g = MakeGrid(9, 6, 4);
  Volume v(g);
  for (size_t i = 0; i < v.data.size(); ++i) v.data[i] = float(i) + 0.5f;
  WriteNpy(tmp / "d.npy", v);
  // volume.at(x=7, y=2, z=3) must be numpy's a[3, 2, 7].
  const auto res = RunCommand("/usr/bin/python3 -c \"import numpy; a = numpy.load('" +
                              (tmp / "d.npy") +
                              "'); print(a.shape, a.dtype, a.flags['C_CONTIGUOUS'], repr(float(a[3, 2, 7])))\"");
  ASSERT_EQ(res.exit_code, 0) << res.output;
  // index 7 + 9 * (2 + 6 * 3) = 187, value 187.5
  ASSERT_EQ(v.at(7, 2, 3), 187.5f);
  EXPECT_EQ(res.output, "(4, 6, 9) float32 True 187.5\n");

  VectorVolume u(g);
  u.data[3 * g.Index(1, 2, 3) + 2] = 42.0f;
  WriteNpy(tmp / "u.npy", u);
  const auto ru = RunCommand("/usr/bin/python3 -c \"import numpy; a = numpy.load('" +
                             (tmp / "u.npy") + "'); print(a.shape, a[3, 2, 1, 2])\"");
  ASSERT_EQ(ru.exit_code, 0) << ru.output;
  EXPECT_EQ(ru.output, "(4, 6, 9, 3) 42.0\n");

  // numpy's own files: float32 C order, float64 (converted), and Fortran order (rejected).
  const auto w = RunCommand(
      "cd " + tmp.path() +
      " && /usr/bin/python3 -c \"import numpy; a = numpy.arange(60, dtype='<f4').reshape(3, 4, 5); "
      "numpy.save('f4.npy', a); numpy.save('f8.npy', a.astype('<f8') / 8); "
      "numpy.save('fo.npy', numpy.asfortranarray(a)); numpy.save('i4.npy', a.astype('<i4'))\"");
  ASSERT_EQ(w.exit_code, 0) << w.output;
  const Volume f4 = ReadNpy(tmp / "f4.npy");
  EXPECT_EQ(f4.grid.nx, 5);
  EXPECT_EQ(f4.grid.nz, 3);
  EXPECT_EQ(f4.at(4, 3, 2), 59.0f);
  EXPECT_EQ(f4.at(1, 2, 0), 11.0f);
  EXPECT_EQ(ReadNpy(tmp / "f8.npy").at(4, 3, 2), 59.0f / 8);
  ExpectErrorContaining([&] { ReadNpy(tmp / "fo.npy"); }, {tmp / "fo.npy", "fortran_order True"});
  ExpectErrorContaining([&] { ReadNpy(tmp / "i4.npy"); }, {tmp / "i4.npy", "dtype '<i4'"});
}

TEST(VolumeIo, DamagedNpyErrorsNameTheFile) {
  TempDir tmp("npy");
  const Volume v = RandomVolume(MakeGrid(8, 8, 8), 2);
  WriteNpy(tmp / "d.npy", v);
  const std::string good = ReadBytes(tmp / "d.npy");
  const std::string f = tmp / "bad.npy";

  WriteBytes(f, good.substr(0, good.size() - 100));
  ExpectErrorContaining([&] { ReadNpy(f); }, {f, "truncated", "expected 2048"});
  WriteBytes(f, good.substr(0, 40));
  ExpectErrorContaining([&] { ReadNpy(f); }, {f, "truncated in the header"});
  WriteBytes(f, good + "xx");
  ExpectErrorContaining([&] { ReadNpy(f); }, {f, "2 bytes after the data"});
  WriteBytes(f, "PK\x03\x04 a zip, not an npy");
  ExpectErrorContaining([&] { ReadNpy(f); }, {f, "bad magic"});
  std::string bad_dict = good;
  bad_dict.replace(bad_dict.find("'shape'"), 7, "'shapy'");
  WriteBytes(f, bad_dict);
  ExpectErrorContaining([&] { ReadNpy(f); }, {f, "header key 'shapy' unknown"});
  std::string bad_tuple = good;
  bad_tuple.replace(bad_tuple.find("(8, 8, 8)"), 9, "(8, 8; 8)");
  WriteBytes(f, bad_tuple);
  ExpectErrorContaining([&] { ReadNpy(f); }, {f, "malformed .npy header"});
  std::string big_endian = good;
  big_endian.replace(big_endian.find("<f4"), 3, ">f4");
  WriteBytes(f, big_endian);
  ExpectErrorContaining([&] { ReadNpy(f); }, {f, "dtype '>f4'"});
  ExpectErrorContaining([&] { ReadNpy(tmp / "none.npy"); }, {tmp / "none.npy", "missing"});
}

TEST(VolumeIo, VdbRoundTripAndWorldPositions) {
  if (!VdbAvailable()) GTEST_SKIP() << "built without OpenVDB";
  TempDir tmp("vdb");
  const Grid g = MakeGrid(12, 10, 8, 0.004, Eigen::Vector3d(-0.05, 0.01, -0.03));
  // A plume-like volume: positive inside a ball, exactly 0 or tiny noise outside.
  Volume density(g, 0.0f);
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x) {
        const double r2 = std::pow(x - 6.0, 2) + std::pow(y - 4.5, 2) + std::pow(z - 3.5, 2);
        density.at(x, y, z) = r2 < 12 ? float(30.0 + 10.0 * std::sin(x + 2.0 * y + 3.0 * z)) : 0.0f;
      }
  density.at(0, 0, 0) = 1e-4f;  // below 1e-4 * max (~4e-3): left inactive, reads back as 0
  density.at(11, 9, 7) = 0.5f;  // above: kept
  VectorVolume velocity(g);
  for (size_t i = 0; i < g.size(); ++i)
    for (int c = 0; c < 3; ++c) velocity.data[3 * i + c] = float(0.01 * (c + 1) * std::cos(0.3 * i));
  const std::string f = tmp / "frame_000000.vdb";
  WriteVdb(f, density, &velocity);

  const Grid info = ReadVdbGridInfo(f);
  EXPECT_EQ(info.nx, g.nx);
  EXPECT_EQ(info.ny, g.ny);
  EXPECT_EQ(info.nz, g.nz);
  EXPECT_NEAR(info.voxel_size_m, g.voxel_size_m, 1e-15);
  EXPECT_LT((info.origin_m - g.origin_m).norm(), 1e-15);

  const Volume rd = ReadVdbDensity(f, g);
  size_t differ = 0;
  for (int z = 0; z < g.nz; ++z)
    for (int y = 0; y < g.ny; ++y)
      for (int x = 0; x < g.nx; ++x) {
        const float expected = (x == 0 && y == 0 && z == 0) ? 0.0f : density.at(x, y, z);
        differ += rd.at(x, y, z) != expected;  // float grid: values stored exactly
      }
  EXPECT_EQ(differ, 0u);
  const VectorVolume rv = ReadVdbVelocity(f, g);
  EXPECT_TRUE(SameBits(rv.data, velocity.data));

#if TOMOFLUID_WITH_OPENVDB
  // What Blender or ParaView see: grid names, class, active voxels and world positions.
  openvdb::initialize();
  openvdb::io::File file(f);
  file.open();
  auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("density"));
  ASSERT_TRUE(grid);
  EXPECT_TRUE(file.hasGrid("velocity"));
  file.close();
  EXPECT_EQ(grid->getGridClass(), openvdb::GRID_FOG_VOLUME);
  EXPECT_EQ(grid->background(), 0.0f);
  size_t active = 0;
  for (size_t i = 0; i < g.size(); ++i) active += density.data[i] != 0.0f;
  EXPECT_EQ(grid->activeVoxelCount(), openvdb::Index64(active - 1));  // minus the tiny one
  EXPECT_FALSE(grid->tree().isValueOn(openvdb::Coord(0, 0, 0)));
  EXPECT_TRUE(grid->tree().isValueOn(openvdb::Coord(11, 9, 7)));
  // Voxel (ix, iy, iz) = VDB index (ix, iy, iz); its centre in world metres.
  for (const auto& [ix, iy, iz] : std::vector<std::array<int, 3>>{{0, 0, 0}, {11, 9, 7}, {3, 8, 2}}) {
    const openvdb::Vec3d w = grid->transform().indexToWorld(openvdb::Coord(ix, iy, iz));
    const Eigen::Vector3d c = g.VoxelCentre(ix, iy, iz);
    EXPECT_NEAR(w.x(), c.x(), 1e-12);
    EXPECT_NEAR(w.y(), c.y(), 1e-12);
    EXPECT_NEAR(w.z(), c.z(), 1e-12);
    EXPECT_EQ(grid->tree().getValue(openvdb::Coord(ix, iy, iz)), rd.at(ix, iy, iz));
  }
  // The grid's corner is the box corner: index -0.5 maps to origin_m.
  const openvdb::Vec3d corner = grid->transform().indexToWorld(openvdb::Vec3d(-0.5, -0.5, -0.5));
  EXPECT_NEAR(corner.x(), g.origin_m.x(), 1e-12);
  EXPECT_NEAR(corner.y(), g.origin_m.y(), 1e-12);
  EXPECT_NEAR(corner.z(), g.origin_m.z(), 1e-12);
#endif

  // Density only; a different grid is refused naming the file.
  WriteVdb(tmp / "d.vdb", density);
  ExpectErrorContaining([&] { ReadVdbVelocity(tmp / "d.vdb", g); }, {tmp / "d.vdb", "no grid 'velocity'"});
  ExpectErrorContaining([&] { ReadVdbDensity(tmp / "d.vdb", MakeGrid(12, 10, 8, 0.005)); },
                        {tmp / "d.vdb", "voxel size"});
  WriteBytes(tmp / "junk.vdb", "not a vdb at all");
  ExpectErrorContaining([&] { ReadVdbDensity(tmp / "junk.vdb", g); }, {tmp / "junk.vdb"});
  EXPECT_FALSE(fs::exists(tmp / ".frame_000000.vdb.tmp"));
}

}  // namespace
}  // namespace tomofluid::recon
