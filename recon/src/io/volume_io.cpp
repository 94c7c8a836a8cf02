#include "tomofluid/recon/volume_io.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <stdexcept>

#include <fmt/format.h>

#if TOMOFLUID_WITH_OPENVDB
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>
#endif

namespace tomofluid::recon {
namespace {

namespace fs = std::filesystem;

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              ".npy I/O below copies little-endian '<f4' bytes directly");

[[noreturn]] void Fail(const std::string& path, const std::string& what) {
  throw std::runtime_error(fmt::format("{}: {}", path, what));
}

std::string TempPathFor(const std::string& path) {
  const fs::path p(path);
  return (p.parent_path() / ("." + p.filename().string() + ".tmp")).string();
}

// Moves a finished temporary file onto its final name.
void CommitTemp(const std::string& tmp, const std::string& path) {
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    Fail(path, fmt::format("write failed ({})", ec.message()));
  }
}

std::string ShapeText(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  if (shape.size() == 1) s += ",";
  return s + ")";
}

int64_t Product(const std::vector<int64_t>& shape) {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

// ---- .npy header parsing: a Python dict literal with 'descr', 'fortran_order', 'shape' ----

class HeaderParser {
 public:
  HeaderParser(const std::string& path, const std::string& text) : path_(path), s_(text) {}

  void Parse(std::string* descr, bool* fortran_order, std::vector<int64_t>* shape) {
    bool have_descr = false, have_order = false, have_shape = false;
    Expect('{');
    while (true) {
      SkipWs();
      if (Peek() == '}') {
        ++i_;
        break;
      }
      const std::string key = String();
      Expect(':');
      if (key == "descr") {
        *descr = String();
        have_descr = true;
      } else if (key == "fortran_order") {
        *fortran_order = Bool();
        have_order = true;
      } else if (key == "shape") {
        *shape = Tuple();
        have_shape = true;
      } else {
        Fail(path_, fmt::format("header key '{}' unknown (expected descr, fortran_order, shape)",
                                key));
      }
      SkipWs();
      if (Peek() == ',') {
        ++i_;
        continue;
      }
      Expect('}');
      break;
    }
    SkipWs();
    if (i_ != s_.size()) Error("text after the closing '}'");
    if (!have_descr) Fail(path_, "header key 'descr' missing");
    if (!have_order) Fail(path_, "header key 'fortran_order' missing");
    if (!have_shape) Fail(path_, "header key 'shape' missing");
  }

 private:
  [[noreturn]] void Error(const std::string& what) const {
    std::string shown = s_;
    while (!shown.empty() && std::isspace(static_cast<unsigned char>(shown.back()))) shown.pop_back();
    Fail(path_, fmt::format("malformed .npy header: {} at character {} of \"{}\"", what, i_,
                            shown.substr(0, 200)));
  }
  char Peek() const { return i_ < s_.size() ? s_[i_] : '\0'; }
  void SkipWs() {
    while (i_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
  }
  void Expect(char c) {
    SkipWs();
    if (Peek() != c) Error(fmt::format("expected '{}'", c));
    ++i_;
  }
  std::string String() {
    SkipWs();
    const char q = Peek();
    if (q != '\'' && q != '"') Error("expected a quoted string");
    const size_t end = s_.find(q, i_ + 1);
    if (end == std::string::npos) Error("unterminated string");
    std::string out = s_.substr(i_ + 1, end - i_ - 1);
    i_ = end + 1;
    return out;
  }
  bool Bool() {
    SkipWs();
    if (s_.compare(i_, 4, "True") == 0) {
      i_ += 4;
      return true;
    }
    if (s_.compare(i_, 5, "False") == 0) {
      i_ += 5;
      return false;
    }
    Error("expected True or False");
  }
  std::vector<int64_t> Tuple() {
    std::vector<int64_t> out;
    Expect('(');
    while (true) {
      SkipWs();
      if (Peek() == ')') {
        ++i_;
        return out;
      }
      if (!std::isdigit(static_cast<unsigned char>(Peek()))) Error("expected a dimension");
      int64_t v = 0;
      while (std::isdigit(static_cast<unsigned char>(Peek()))) {
        if (v > (std::numeric_limits<int64_t>::max() - 9) / 10) Error("dimension too large");
        v = v * 10 + (s_[i_++] - '0');
      }
      // numpy writes a trailing 'L' in Python 2 era files.
      if (Peek() == 'L') ++i_;
      out.push_back(v);
      SkipWs();
      if (Peek() == ',') {
        ++i_;
        continue;
      }
      Expect(')');
      return out;
    }
  }

  const std::string& path_;
  const std::string& s_;
  size_t i_ = 0;
};

}  // namespace

// ---- NumPy .npy ----

void WriteNpyArray(const std::string& path, const std::vector<int64_t>& shape, const float* data) {
  for (int64_t d : shape)
    if (d < 0) throw std::invalid_argument(fmt::format("{}: negative dimension in shape {}", path,
                                                       ShapeText(shape)));
  std::string dict = fmt::format("{{'descr': '<f4', 'fortran_order': False, 'shape': {}, }}",
                                 ShapeText(shape));
  // Version 1.0: 6 magic bytes, 2 version bytes, uint16 header length; numpy pads the header with
  // spaces and a final '\n' so that the data starts on a 64-byte boundary.
  const size_t unpadded = 10 + dict.size() + 1;
  dict.append((64 - unpadded % 64) % 64, ' ');
  dict.push_back('\n');
  if (dict.size() > 65535) Fail(path, "shape too long for a version 1.0 header");
  std::string preamble("\x93NUMPY\x01\x00", 8);
  preamble.push_back(char(dict.size() & 0xff));
  preamble.push_back(char(dict.size() >> 8));

  const std::string tmp = TempPathFor(path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) Fail(path, fmt::format("write failed ({})", std::strerror(errno)));
    out.write(preamble.data(), std::streamsize(preamble.size()));
    out.write(dict.data(), std::streamsize(dict.size()));
    out.write(reinterpret_cast<const char*>(data),
              std::streamsize(size_t(Product(shape)) * sizeof(float)));
    out.flush();
    if (!out) {
      const int err = errno;
      out.close();
      std::error_code ec;
      fs::remove(tmp, ec);
      Fail(path, fmt::format("write failed ({})", std::strerror(err)));
    }
  }
  CommitTemp(tmp, path);
}

NpyArray ReadNpyArray(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) Fail(path, "missing");
  const uintmax_t file_size = fs::file_size(path, ec);
  if (ec) Fail(path, fmt::format("cannot be read ({})", ec.message()));
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path, fmt::format("cannot be read ({})", std::strerror(errno)));

  unsigned char pre[12] = {};
  in.read(reinterpret_cast<char*>(pre), 8);
  if (in.gcount() < 8 || std::memcmp(pre, "\x93NUMPY", 6) != 0)
    Fail(path, "not a .npy file (bad magic; expected \\x93NUMPY)");
  const int major = pre[6], minor = pre[7];
  if ((major != 1 && major != 2 && major != 3) || minor != 0)
    Fail(path, fmt::format(".npy format version {}.{} (expected 1.0, 2.0 or 3.0)", major, minor));
  const int len_bytes = major == 1 ? 2 : 4;
  in.read(reinterpret_cast<char*>(pre + 8), len_bytes);
  if (in.gcount() < len_bytes) Fail(path, "truncated in the header");
  uint64_t header_len = 0;
  for (int b = len_bytes - 1; b >= 0; --b) header_len = (header_len << 8) | pre[8 + b];
  const uint64_t data_offset = 8 + len_bytes + header_len;
  if (data_offset > file_size)
    Fail(path, fmt::format("truncated in the header ({} bytes, header says {})", file_size,
                           data_offset));
  std::string header(header_len, '\0');
  in.read(header.data(), std::streamsize(header_len));
  if (uint64_t(in.gcount()) != header_len) Fail(path, "truncated in the header");
  if (header.empty() || header.back() != '\n')
    Fail(path, "malformed .npy header (expected it to end in a newline)");

  std::string descr;
  bool fortran_order = false;
  NpyArray array;
  HeaderParser(path, header).Parse(&descr, &fortran_order, &array.shape);
  if (descr != "<f4" && descr != "<f8")
    Fail(path, fmt::format("dtype '{}' (expected '<f4' float32, or '<f8' float64)", descr));
  if (fortran_order)
    Fail(path, "fortran_order True (expected C order: save numpy.ascontiguousarray(a))");
  const size_t item = descr == "<f4" ? 4 : 8;
  uint64_t count = 1;
  for (int64_t d : array.shape) {
    if (d != 0 && count > std::numeric_limits<uint64_t>::max() / 8 / uint64_t(d))
      Fail(path, fmt::format("shape {} too large", ShapeText(array.shape)));
    count *= uint64_t(d);
  }
  const uint64_t expected = count * item, found = file_size - data_offset;
  if (found < expected)
    Fail(path, fmt::format("truncated: {} data bytes, expected {} for shape {} of '{}'", found,
                           expected, ShapeText(array.shape), descr));
  if (found > expected)
    Fail(path, fmt::format("{} bytes after the data of shape {} of '{}' (expected none)",
                           found - expected, ShapeText(array.shape), descr));

  array.data.resize(count);
  if (item == 4) {
    in.read(reinterpret_cast<char*>(array.data.data()), std::streamsize(expected));
    if (uint64_t(in.gcount()) != expected) Fail(path, "truncated while reading the data");
  } else {
    std::vector<double> buffer(count);
    in.read(reinterpret_cast<char*>(buffer.data()), std::streamsize(expected));
    if (uint64_t(in.gcount()) != expected) Fail(path, "truncated while reading the data");
    std::transform(buffer.begin(), buffer.end(), array.data.begin(),
                   [](double v) { return float(v); });
  }
  return array;
}

void WriteNpy(const std::string& path, const Volume& volume) {
  const Grid& g = volume.grid;
  if (volume.data.size() != g.size())
    throw std::invalid_argument(fmt::format("{}: volume has {} values for a {}x{}x{} grid", path,
                                            volume.data.size(), g.nx, g.ny, g.nz));
  WriteNpyArray(path, {g.nz, g.ny, g.nx}, volume.data.data());
}

void WriteNpy(const std::string& path, const VectorVolume& velocity) {
  const Grid& g = velocity.grid;
  if (velocity.data.size() != 3 * g.size())
    throw std::invalid_argument(fmt::format("{}: vector volume has {} values for a {}x{}x{} grid",
                                            path, velocity.data.size(), g.nx, g.ny, g.nz));
  WriteNpyArray(path, {g.nz, g.ny, g.nx, 3}, velocity.data.data());
}

void WriteNpyImage(const std::string& path, const cv::Mat& image) {
  if (image.type() != CV_32FC1)
    throw std::invalid_argument(fmt::format("{}: image must be single-channel CV_32F", path));
  const cv::Mat c = image.isContinuous() ? image : image.clone();
  WriteNpyArray(path, {c.rows, c.cols}, c.ptr<float>());
}

namespace {

Grid GridFromShape(const std::string& path, const NpyArray& a, size_t rank, const char* expected) {
  bool ok = a.shape.size() == rank;
  for (size_t i = 0; ok && i < 3; ++i)
    ok = a.shape[i] >= 1 && a.shape[i] <= std::numeric_limits<int>::max();
  if (ok && rank == 4) ok = a.shape[3] == 3;
  if (!ok) Fail(path, fmt::format("shape {} (expected {})", ShapeText(a.shape), expected));
  Grid g;
  g.nz = int(a.shape[0]);
  g.ny = int(a.shape[1]);
  g.nx = int(a.shape[2]);
  g.voxel_size_m = 1.0;
  return g;
}

void CheckDims(const std::string& path, const Grid& found, const Grid& expected) {
  if (found.nx != expected.nx || found.ny != expected.ny || found.nz != expected.nz)
    Fail(path, fmt::format("shape (nz, ny, nx) = ({}, {}, {}) (expected ({}, {}, {}) from the "
                           "grid)",
                           found.nz, found.ny, found.nx, expected.nz, expected.ny, expected.nx));
}

}  // namespace

Volume ReadNpy(const std::string& path) {
  NpyArray a = ReadNpyArray(path);
  Volume v;
  v.grid = GridFromShape(path, a, 3, "(nz, ny, nx), each >= 1");
  v.data = std::move(a.data);
  return v;
}

Volume ReadNpy(const std::string& path, const Grid& grid) {
  Volume v = ReadNpy(path);
  CheckDims(path, v.grid, grid);
  v.grid = grid;
  return v;
}

VectorVolume ReadNpyVector(const std::string& path) {
  NpyArray a = ReadNpyArray(path);
  VectorVolume v;
  v.grid = GridFromShape(path, a, 4, "(nz, ny, nx, 3), each >= 1");
  v.data = std::move(a.data);
  return v;
}

VectorVolume ReadNpyVector(const std::string& path, const Grid& grid) {
  VectorVolume v = ReadNpyVector(path);
  CheckDims(path, v.grid, grid);
  v.grid = grid;
  return v;
}

cv::Mat ReadNpyImage(const std::string& path) {
  const NpyArray a = ReadNpyArray(path);
  if (a.shape.size() != 2 || a.shape[0] < 1 || a.shape[1] < 1 ||
      a.shape[0] > std::numeric_limits<int>::max() || a.shape[1] > std::numeric_limits<int>::max())
    Fail(path, fmt::format("shape {} (expected (rows, cols), each >= 1)", ShapeText(a.shape)));
  cv::Mat m(int(a.shape[0]), int(a.shape[1]), CV_32FC1);
  std::memcpy(m.ptr<float>(), a.data.data(), a.data.size() * sizeof(float));
  return m;
}

// ---- OpenVDB ----

std::string VdbWriteOptions::Check() const {
  if (!(density_inactive_fraction >= 0.0) || !std::isfinite(density_inactive_fraction))
    return fmt::format("VdbWriteOptions::density_inactive_fraction = {}, expected a finite "
                       "value >= 0",
                       density_inactive_fraction);
  if (!(velocity_inactive_m_per_s >= 0.0) || !std::isfinite(velocity_inactive_m_per_s))
    return fmt::format("VdbWriteOptions::velocity_inactive_m_per_s = {}, expected a finite "
                       "value >= 0",
                       velocity_inactive_m_per_s);
  return {};
}

#if TOMOFLUID_WITH_OPENVDB

namespace {

constexpr const char* kDimsMeta = "tomofluid_dims";

void InitVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

openvdb::math::Transform::Ptr TransformFor(const Grid& g) {
  // Index (i, j, k) -> voxel_size * (i, j, k) + origin + voxel_size / 2: VDB's voxel centres sit
  // on integer index coordinates, ours at origin + voxel_size * (i + 0.5).
  auto xform = openvdb::math::Transform::createLinearTransform(g.voxel_size_m);
  const Eigen::Vector3d c0 = g.VoxelCentre(0, 0, 0);
  xform->postTranslate(openvdb::Vec3d(c0.x(), c0.y(), c0.z()));
  return xform;
}

openvdb::CoordBBox BBoxFor(const Grid& g) {
  return openvdb::CoordBBox(openvdb::Coord(0, 0, 0), openvdb::Coord(g.nx - 1, g.ny - 1, g.nz - 1));
}

void CheckGridArg(const std::string& path, const Grid& g) {
  const std::string problem = g.Check();
  if (!problem.empty()) throw std::invalid_argument(fmt::format("{}: {}", path, problem));
}

openvdb::GridBase::Ptr ReadGrid(const std::string& path, const std::string& name) {
  InitVdb();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) Fail(path, "missing");
  try {
    openvdb::io::File file(path);
    file.open();
    if (!file.hasGrid(name)) {
      std::string names;
      for (auto it = file.beginName(); it != file.endName(); ++it)
        names += (names.empty() ? "" : ", ") + it.gridName();
      Fail(path, fmt::format("no grid '{}' (grids: {})", name, names.empty() ? "none" : names));
    }
    openvdb::GridBase::Ptr grid = file.readGrid(name);
    file.close();
    return grid;
  } catch (const openvdb::Exception& e) {
    Fail(path, fmt::format("cannot be read as OpenVDB ({})", e.what()));
  }
}

// Checks that a grid's transform is the one TransformFor(expected) writes.
void CheckTransform(const std::string& path, const openvdb::GridBase& vdb, const Grid& expected) {
  const openvdb::math::Transform& xf = vdb.transform();
  const openvdb::Vec3d vs = xf.voxelSize();
  const openvdb::Vec3d c0 = xf.indexToWorld(openvdb::Coord(0, 0, 0));
  const Eigen::Vector3d e0 = expected.VoxelCentre(0, 0, 0);
  // Relative 1e-9: the transform is stored in double; anything looser is a different grid.
  const double tol = 1e-9 * expected.voxel_size_m;
  const bool ok = xf.isLinear() && std::abs(vs.x() - expected.voxel_size_m) <= tol &&
                  std::abs(vs.y() - expected.voxel_size_m) <= tol &&
                  std::abs(vs.z() - expected.voxel_size_m) <= tol &&
                  std::abs(c0.x() - e0.x()) <= tol && std::abs(c0.y() - e0.y()) <= tol &&
                  std::abs(c0.z() - e0.z()) <= tol;
  if (!ok)
    Fail(path, fmt::format("grid '{}': voxel size ({}, {}, {}) m, voxel (0,0,0) centre ({}, {}, "
                           "{}) m (expected {} m and ({}, {}, {}) m from the grid)",
                           vdb.getName(), vs.x(), vs.y(), vs.z(), c0.x(), c0.y(), c0.z(),
                           expected.voxel_size_m, e0.x(), e0.y(), e0.z()));
}

}  // namespace

bool VdbAvailable() { return true; }

void WriteVdb(const std::string& path, const Volume& density, const VectorVolume* velocity,
              const VdbWriteOptions& options) {
  const std::string problem = options.Check();
  if (!problem.empty()) throw std::invalid_argument(fmt::format("{}: {}", path, problem));
  const Grid& g = density.grid;
  CheckGridArg(path, g);
  if (density.data.size() != g.size())
    throw std::invalid_argument(fmt::format("{}: density has {} values for a {}x{}x{} grid",
                                            path, density.data.size(), g.nx, g.ny, g.nz));
  if (velocity && (!(velocity->grid == g) || velocity->data.size() != 3 * g.size()))
    throw std::invalid_argument(fmt::format(
        "{}: velocity grid {}x{}x{} ({} m) differs from the density grid {}x{}x{} ({} m)", path,
        velocity->grid.nx, velocity->grid.ny, velocity->grid.nz, velocity->grid.voxel_size_m,
        g.nx, g.ny, g.nz, g.voxel_size_m));
  InitVdb();
  const auto xform = TransformFor(g);
  const openvdb::Vec3i dims(g.nx, g.ny, g.nz);
  openvdb::GridPtrVec grids;

  float max_abs = 0.0f;
  for (float v : density.data)
    if (std::abs(v) > max_abs) max_abs = std::abs(v);  // NaN compares false: ignored
  const float tolerance = float(options.density_inactive_fraction * max_abs);
  auto dgrid = openvdb::FloatGrid::create(0.0f);
  {
    // Our memory order (x fastest) is OpenVDB's LayoutXYZ; the dense view only reads.
    openvdb::tools::Dense<float, openvdb::tools::LayoutXYZ> dense(
        BBoxFor(g), const_cast<float*>(density.data.data()));
    openvdb::tools::copyFromDense(dense, *dgrid, tolerance);
  }
  dgrid->setName("density");
  dgrid->setGridClass(openvdb::GRID_FOG_VOLUME);
  dgrid->setTransform(xform);
  dgrid->insertMeta(kDimsMeta, openvdb::Vec3IMetadata(dims));
  grids.push_back(dgrid);

  if (velocity) {
    std::vector<openvdb::Vec3s> vec(g.size());
    for (size_t i = 0; i < vec.size(); ++i)
      vec[i] = openvdb::Vec3s(velocity->data[3 * i], velocity->data[3 * i + 1],
                              velocity->data[3 * i + 2]);
    auto vgrid = openvdb::Vec3SGrid::create(openvdb::Vec3s(0.0f));
    openvdb::tools::Dense<openvdb::Vec3s, openvdb::tools::LayoutXYZ> dense(BBoxFor(g),
                                                                           vec.data());
    openvdb::tools::copyFromDense(dense, *vgrid,
                                  openvdb::Vec3s(float(options.velocity_inactive_m_per_s)));
    vgrid->setName("velocity");
    vgrid->setVectorType(openvdb::VEC_CONTRAVARIANT_RELATIVE);
    vgrid->setIsInWorldSpace(true);
    vgrid->setTransform(xform->copy());
    vgrid->insertMeta(kDimsMeta, openvdb::Vec3IMetadata(dims));
    grids.push_back(vgrid);
  }

  const std::string tmp = TempPathFor(path);
  try {
    openvdb::io::File file(tmp);
    file.write(grids);
    file.close();
  } catch (const openvdb::Exception& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    Fail(path, fmt::format("write failed ({})", e.what()));
  }
  CommitTemp(tmp, path);
}

Grid ReadVdbGridInfo(const std::string& path) {
  const openvdb::GridBase::Ptr vdb = ReadGrid(path, "density");
  const auto meta = vdb->getMetadata<openvdb::Vec3IMetadata>(kDimsMeta);
  if (!meta) Fail(path, fmt::format("grid 'density' has no '{}' metadata (not written by "
                                    "TomoFluid?)",
                                    kDimsMeta));
  const openvdb::math::Transform& xf = vdb->transform();
  const openvdb::Vec3d vs = xf.voxelSize();
  if (!xf.isLinear() || std::abs(vs.x() - vs.y()) > 1e-12 * vs.x() ||
      std::abs(vs.x() - vs.z()) > 1e-12 * vs.x())
    Fail(path, fmt::format("grid 'density': transform is not a uniform scale (voxel size {}, "
                           "{}, {})",
                           vs.x(), vs.y(), vs.z()));
  Grid g;
  g.nx = meta->value().x();
  g.ny = meta->value().y();
  g.nz = meta->value().z();
  g.voxel_size_m = vs.x();
  const openvdb::Vec3d c0 = xf.indexToWorld(openvdb::Coord(0, 0, 0));
  g.origin_m = Eigen::Vector3d(c0.x(), c0.y(), c0.z()) - Eigen::Vector3d::Constant(0.5 * vs.x());
  const std::string problem = g.Check();
  if (!problem.empty()) Fail(path, problem);
  return g;
}

Volume ReadVdbDensity(const std::string& path, const Grid& grid) {
  CheckGridArg(path, grid);
  const openvdb::GridBase::Ptr base = ReadGrid(path, "density");
  const auto fgrid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
  if (!fgrid) Fail(path, fmt::format("grid 'density' holds {} (expected float)", base->valueType()));
  CheckTransform(path, *fgrid, grid);
  Volume v(grid);
  openvdb::tools::Dense<float, openvdb::tools::LayoutXYZ> dense(BBoxFor(grid), v.data.data());
  openvdb::tools::copyToDense(*fgrid, dense);
  return v;
}

VectorVolume ReadVdbVelocity(const std::string& path, const Grid& grid) {
  CheckGridArg(path, grid);
  const openvdb::GridBase::Ptr base = ReadGrid(path, "velocity");
  const auto vgrid = openvdb::gridPtrCast<openvdb::Vec3SGrid>(base);
  if (!vgrid) Fail(path, fmt::format("grid 'velocity' holds {} (expected vec3s)", base->valueType()));
  CheckTransform(path, *vgrid, grid);
  std::vector<openvdb::Vec3s> vec(grid.size());
  openvdb::tools::Dense<openvdb::Vec3s, openvdb::tools::LayoutXYZ> dense(BBoxFor(grid),
                                                                         vec.data());
  openvdb::tools::copyToDense(*vgrid, dense);
  VectorVolume v(grid);
  for (size_t i = 0; i < vec.size(); ++i)
    for (int c = 0; c < 3; ++c) v.data[3 * i + c] = vec[i][c];
  return v;
}

#else  // !TOMOFLUID_WITH_OPENVDB

namespace {
[[noreturn]] void NoVdb(const std::string& path) {
  Fail(path, "this build has no OpenVDB support (configure with -DTOMOFLUID_WITH_OPENVDB=ON)");
}
}  // namespace

bool VdbAvailable() { return false; }
void WriteVdb(const std::string& path, const Volume&, const VectorVolume*,
              const VdbWriteOptions&) {
  NoVdb(path);
}
Grid ReadVdbGridInfo(const std::string& path) { NoVdb(path); }
Volume ReadVdbDensity(const std::string& path, const Grid&) { NoVdb(path); }
VectorVolume ReadVdbVelocity(const std::string& path, const Grid&) { NoVdb(path); }

#endif

}  // namespace tomofluid::recon
