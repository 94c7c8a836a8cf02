#include "tomofluid/recon/volume_sequence.hpp"

#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "tomofluid/recon/volume_io.hpp"
#include "tomofluid/base/yaml_reader.hpp"

namespace tomofluid::recon {

void VolumeSequence::Save(const std::string& dir) const {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  out << YAML::Key << "grid" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "nx" << YAML::Value << grid.nx;
  out << YAML::Key << "ny" << YAML::Value << grid.ny;
  out << YAML::Key << "nz" << YAML::Value << grid.nz;
  out << YAML::Key << "voxel_size_m" << YAML::Value << grid.voxel_size_m;
  out << YAML::Key << "origin_m" << YAML::Value << YAML::Flow << YAML::BeginSeq << grid.origin_m.x()
      << grid.origin_m.y() << grid.origin_m.z() << YAML::EndSeq;
  out << YAML::EndMap;
  out << YAML::Key << "frames" << YAML::Value << YAML::Flow << frames;
  out << YAML::Key << "velocity" << YAML::Value << has_velocity;
  out << YAML::EndMap;
  const std::string path = dir + "/volumes.yaml";
  std::ofstream f(path);
  f << out.c_str() << "\n";
  if (!f) throw std::runtime_error(path + ": write failed");
}

VolumeSequence VolumeSequence::Load(const std::string& dir) {
  const std::string path = dir + "/volumes.yaml";
  base::YamlMap root(base::LoadYamlFile(path), path, "", "a map with grid, frames, velocity",
                     base::YamlRules::Lenient());
  VolumeSequence s;
  {
    auto g = root.Map("grid", "a map with nx, ny, nz, voxel_size_m, origin_m", /*required=*/true);
    s.grid.nx = g.Required<int>("nx", "voxels along x");
    s.grid.ny = g.Required<int>("ny", "voxels along y");
    s.grid.nz = g.Required<int>("nz", "voxels along z");
    s.grid.voxel_size_m = g.Required<double>("voxel_size_m", "a voxel edge length in metres");
    const auto origin = g.Required<std::vector<double>>("origin_m", "[x, y, z] in metres");
    if (origin.size() != 3)
      g.Fail("origin_m", fmt::format("found a list of {}", origin.size()), "[x, y, z] in metres");
    s.grid.origin_m = Eigen::Vector3d(origin[0], origin[1], origin[2]);
    g.RejectUnknown();
  }
  s.frames = root.Required<std::vector<int64_t>>("frames", "a list of frame indices");
  root.Read("velocity", &s.has_velocity);
  root.RejectUnknown();
  if (const std::string e = s.grid.Check(); !e.empty()) base::ThrowCheckError(path, "grid", e);
  return s;
}

std::string VolumeSequence::DensityPath(const std::string& dir, int64_t frame, const char* ext) {
  return fmt::format("{}/density/frame_{:06d}.{}", dir, frame, ext);
}

std::string VolumeSequence::VelocityPath(const std::string& dir, int64_t frame) {
  return fmt::format("{}/velocity/frame_{:06d}.npy", dir, frame);
}

Volume VolumeSequence::ReadDensity(const std::string& dir, int64_t frame) const {
  return ReadNpy(DensityPath(dir, frame), grid);
}

VectorVolume VolumeSequence::ReadVelocity(const std::string& dir, int64_t frame) const {
  return ReadNpyVector(VelocityPath(dir, frame), grid);
}

}  // namespace tomofluid::recon
