#include "tomofluid/recon/volume_sequence.hpp"

#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "tomofluid/recon/volume_io.hpp"
#include "io/yaml_reader.hpp"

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
  detail::YamlMap root(detail::LoadYamlFile(path), path, "");
  VolumeSequence s;
  {
    auto g = root.Sub("grid");
    for (const char* k : {"nx", "ny", "nz", "voxel_size_m", "origin_m"})
      if (!g.Has(k)) g.Fail(g.Key(k), "missing");
    g.Read("nx", &s.grid.nx);
    g.Read("ny", &s.grid.ny);
    g.Read("nz", &s.grid.nz);
    g.Read("voxel_size_m", &s.grid.voxel_size_m);
    g.ReadVector3("origin_m", s.grid.origin_m.data());
    g.RejectUnknown();
  }
  if (!root.Has("frames")) root.Fail("frames", "missing (expected a list of frame indices)");
  root.Read("frames", &s.frames);
  root.Read("velocity", &s.has_velocity);
  root.RejectUnknown();
  if (const std::string e = s.grid.Check(); !e.empty()) root.Fail("grid", e);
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
