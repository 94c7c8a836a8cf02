#include "tomofluid/calib/rig.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include "calib_internal.hpp"
#include "tomofluid/base/yaml_reader.hpp"
#include "mrcal_c.hpp"

namespace tomofluid::calib {

using internal::FormatDouble;

// ---------------------------------------------------------------------------------------------
// VolumeBox

std::string VolumeBox::Check() const {
  static const char* kAxis[3] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(min_m[i])) {
      return fmt::format("min_m.{} = {} (expected a finite number)", kAxis[i], min_m[i]);
    }
    if (!std::isfinite(max_m[i])) {
      return fmt::format("max_m.{} = {} (expected a finite number)", kAxis[i], max_m[i]);
    }
    if (!(max_m[i] > min_m[i])) {
      return fmt::format("max_m.{} = {} is not above min_m.{} = {} (expected max_m > min_m on "
                         "each axis)",
                         kAxis[i], max_m[i], kAxis[i], min_m[i]);
    }
  }
  if (!std::isfinite(voxel_size_m) || !(voxel_size_m > 0.0)) {
    return fmt::format("voxel_size_m = {} (expected a finite size > 0)", voxel_size_m);
  }
  return {};
}

namespace {

// ---------------------------------------------------------------------------------------------
// Files

[[noreturn]] void FailFile(const std::string& path, const std::string& what) {
  throw std::runtime_error(fmt::format("{}: {} ({})", path, what, std::strerror(errno)));
}

std::string ReadFile(const std::string& path) {
  errno = 0;
  std::unique_ptr<FILE, int (*)(FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) FailFile(path, "cannot open");
  std::string content;
  char buffer[65536];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file.get())) > 0) content.append(buffer, n);
  // fopen() of a folder succeeds on Linux; the read then fails with EISDIR.
  if (std::ferror(file.get())) FailFile(path, "cannot read");
  return content;
}

void WriteFile(const std::string& path, const std::string& content) {
  errno = 0;
  std::unique_ptr<FILE, int (*)(FILE*)> file(std::fopen(path.c_str(), "wb"), &std::fclose);
  if (!file) FailFile(path, "cannot open for writing");
  if (std::fwrite(content.data(), 1, content.size(), file.get()) != content.size()) {
    FailFile(path, "cannot write");
  }
  // fclose() flushes; a full disk often shows up only here.
  if (std::fclose(file.release()) != 0) FailFile(path, "cannot write");
}

// ---------------------------------------------------------------------------------------------
// Reading YAML (tomofluid/base/yaml_reader.hpp): every failure names the file and the key path.

using base::YamlMap;

std::string ReadName(YamlMap& m, const std::string& key) {
  const std::string value = m.Required<std::string>(key, "a non-empty string");
  if (value.empty()) m.Fail(key, "found ''", "a non-empty string");
  return value;
}

int ReadPositiveInt(const YAML::Node& node, const std::string& file, const std::string& key) {
  const char* kExpected = "a positive integer";
  const int value = base::ReadYamlValue<int>(node, file, key, kExpected);
  if (value <= 0) base::ThrowYamlError(file, key, "found " + base::DescribeYaml(node), kExpected);
  return value;
}

// A list of numbers; `length` < 0 accepts any length.
std::vector<double> ReadDoubles(YamlMap& m, const std::string& key, int length,
                                const std::string& expected) {
  const YAML::Node node = m.Get(key);
  if (!node.IsSequence() || (length >= 0 && static_cast<int>(node.size()) != length))
    m.Fail(key, "found " + base::DescribeYaml(node), expected);
  return base::ReadYamlValue<std::vector<double>>(node, m.file(), m.Key(key), expected);
}

constexpr const char* kCameraKeysHelp = "a map with name, imagersize, model, intrinsics, "
                                        "rt_cam_from_world, or with cameramodel (and name)";

CameraModel ReadCamera(const YAML::Node& node, const std::string& file, const std::string& path,
                       const std::filesystem::path& rig_folder) {
  CameraModel camera;
  YamlMap m(node, file, path, kCameraKeysHelp);
  if (node["cameramodel"].IsDefined()) {
    m.Expect({{"name", false, "a camera name"}, {"cameramodel", true, "a .cameramodel file"}});
    std::filesystem::path model_path(ReadName(m, "cameramodel"));
    if (model_path.is_relative()) model_path = rig_folder / model_path;
    try {
      camera = LoadCameraModel(model_path.string());
    } catch (const std::runtime_error& e) {
      // The inner message names the .cameramodel file; prefix where the reference is.
      m.Fail("cameramodel", e.what(), "a readable mrcal .cameramodel file");
    }
    if (m.Has("name")) camera.name = ReadName(m, "name");
    return camera;
  }

  m.Expect({{"name", true, "a camera name"},
            {"imagersize", true, "[width, height]"},
            {"model", true, "orthographic or an mrcal lens model name"},
            {"intrinsics", true, "a list of the model's parameters"},
            {"rt_cam_from_world", true, "[rx, ry, rz, tx, ty, tz]"}});
  camera.name = ReadName(m, "name");

  const YAML::Node size = m.Get("imagersize");
  if (!size.IsSequence() || size.size() != 2)
    m.Fail("imagersize", "found " + base::DescribeYaml(size), "[width, height]");
  camera.width = ReadPositiveInt(size[0], file, m.Key("imagersize[0]"));
  camera.height = ReadPositiveInt(size[1], file, m.Key("imagersize[1]"));

  camera.lensmodel = ReadName(m, "model");
  camera.intrinsics = ReadDoubles(m, "intrinsics", -1, "a list of the model's parameters");
  const std::vector<double> rt = ReadDoubles(m, "rt_cam_from_world", 6, "[rx, ry, rz, tx, ty, tz]");
  std::copy(rt.begin(), rt.end(), camera.rt_cam_from_world.begin());

  // What the readers above cannot see alone: the model name, and the intrinsics count it implies.
  if (const auto error = internal::CheckCameraFields(camera))
    base::ThrowCheckError(file, path, error->key + ": " + error->message);
  return camera;
}

VolumeBox ReadVolume(YamlMap m) {
  const char* kPoint = "[x, y, z] in metres";
  m.Expect({{"min_m", true, kPoint},
            {"max_m", true, kPoint},
            {"voxel_size_m", true, "a voxel edge length in metres"}});
  VolumeBox volume;
  const auto min_m = ReadDoubles(m, "min_m", 3, kPoint);
  const auto max_m = ReadDoubles(m, "max_m", 3, kPoint);
  volume.min_m = Eigen::Vector3d(min_m[0], min_m[1], min_m[2]);
  volume.max_m = Eigen::Vector3d(max_m[0], max_m[1], max_m[2]);
  volume.voxel_size_m = m.Required<double>("voxel_size_m", "a number");
  const std::string error = volume.Check();
  if (!error.empty()) m.FailCheck(error);
  return volume;
}

// Checks what LoadRig() would reject, so that SaveRig() never writes a file it cannot read.
void CheckRigForWriting(const Rig& rig, const std::string& path) {
  auto fail = [&path](const std::string& key, const std::string& message) {
    throw std::runtime_error(fmt::format("{}: {}: {}", path, key, message));
  };
  if (rig.cameras.empty()) fail("cameras", "empty (expected at least one camera)");
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const CameraModel& camera = rig.cameras[i];
    const std::string key = fmt::format("cameras[{}]", i);
    if (camera.name.empty()) fail(key + ".name", "empty (expected a non-empty string)");
    if (const auto error = internal::CheckCameraFields(camera)) {
      fail(key + "." + error->key, error->message);
    }
    for (size_t j = 0; j < i; ++j) {
      if (rig.cameras[j].name == camera.name) {
        fail(key + ".name", fmt::format("'{}' repeats cameras[{}].name (expected unique names)",
                                        camera.name, j));
      }
    }
  }
  if (rig.volume) {
    const std::string error = rig.volume->Check();
    if (!error.empty()) fail("volume", error);
  }
}

// A string as a YAML scalar, quoted only where YAML needs it.
std::string YamlScalar(const std::string& text) {
  YAML::Emitter emitter;
  emitter << text;
  return emitter.c_str();
}

template <typename Container>
std::string FlowList(const Container& values) {
  std::string text = "[";
  for (const double value : values) {
    text += (text.size() > 1 ? ", " : "") + FormatDouble(value);
  }
  return text + "]";
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// rig.yaml

Rig LoadRig(const std::string& path) {
  const YAML::Node parsed = base::ParseYamlText(ReadFile(path), path);
  YamlMap root(parsed, path, "", "a map with cameras and, optionally, volume");
  root.Expect({{"cameras", true, "a list of cameras"},
               {"volume", false, "a map with min_m, max_m, voxel_size_m"}});
  // Key paths below are relative to the top level, as in "cameras[2].imagersize".
  const YAML::Node cameras = root.Get("cameras");
  if (!cameras.IsSequence() || cameras.size() == 0)
    root.Fail("cameras", "found " + base::DescribeYaml(cameras), "a list of at least one camera");

  const std::filesystem::path rig_folder = std::filesystem::path(path).parent_path();
  Rig rig;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const std::string key = fmt::format("cameras[{}]", i);
    rig.cameras.push_back(ReadCamera(cameras[i], path, key, rig_folder));
    for (size_t j = 0; j < i; ++j) {
      if (rig.cameras[j].name == rig.cameras[i].name) {
        base::ThrowYamlError(path, key + ".name",
                             fmt::format("'{}' repeats cameras[{}].name", rig.cameras[i].name, j),
                             "unique names");
      }
    }
  }
  if (root.Has("volume"))
    rig.volume = ReadVolume(root.Map("volume", "a map with min_m, max_m, voxel_size_m", true));
  return rig;
}

void SaveRig(const Rig& rig, const std::string& path) {
  CheckRigForWriting(rig, path);
  std::string out =
      "# TomoFluid rig (schema: docs/formats.md). rt_cam_from_world maps world points into the\n"
      "# camera frame: rotation vector (rad), then translation (m).\n"
      "cameras:\n";
  for (const CameraModel& camera : rig.cameras) {
    out += fmt::format("  - name: {}\n", YamlScalar(camera.name));
    out += fmt::format("    imagersize: [{}, {}]\n", camera.width, camera.height);
    out += fmt::format("    model: {}\n", YamlScalar(camera.lensmodel));
    out += fmt::format("    intrinsics: {}\n", FlowList(camera.intrinsics));
    out += fmt::format("    rt_cam_from_world: {}\n", FlowList(camera.rt_cam_from_world));
  }
  if (rig.volume) {
    const VolumeBox& volume = *rig.volume;
    out += "volume:\n";
    out += fmt::format("  min_m: {}\n", FlowList(volume.min_m));
    out += fmt::format("  max_m: {}\n", FlowList(volume.max_m));
    out += fmt::format("  voxel_size_m: {}\n", FormatDouble(volume.voxel_size_m));
  }
  WriteFile(path, out);
}

// ---------------------------------------------------------------------------------------------
// mrcal .cameramodel

CameraModel LoadCameraModel(const std::string& path) {
  // Read the file ourselves first: mrcal's reader only prints "Couldn't open" to stderr, and
  // this gives the errno reason in the exception.
  const std::string content = ReadFile(path);
  std::unique_ptr<mrcal_cameramodel_t, void (*)(mrcal_cameramodel_t*)> model(
      mrcal_read_cameramodel_string(content.data(), static_cast<int>(content.size())),
      [](mrcal_cameramodel_t* m) { mrcal_free_cameramodel(&m); });
  if (!model) {
    // libmrcal prints its reason (e.g. "Incomplete cameramodel. Need keys: ...") on stderr.
    throw std::runtime_error(fmt::format(
        "{}: not a valid mrcal .cameramodel (libmrcal's parser rejected it; its reason is on "
        "stderr)",
        path));
  }

  CameraModel camera;
  camera.name = std::filesystem::path(path).stem().string();
  char name[1024];
  if (!mrcal_lensmodel_name(name, sizeof(name), &model->lensmodel)) {
    throw std::runtime_error(fmt::format("{}: lensmodel: cannot name the parsed lens model", path));
  }
  camera.lensmodel = name;
  // The parser reads unsigned values; beyond INT_MAX they wrap negative and Check() rejects them.
  camera.width = static_cast<int>(model->imagersize[0]);
  camera.height = static_cast<int>(model->imagersize[1]);
  const int num_params = mrcal_lensmodel_num_params(&model->lensmodel);
  camera.intrinsics.assign(model->intrinsics, model->intrinsics + num_params);
  std::copy(model->rt_cam_ref, model->rt_cam_ref + 6, camera.rt_cam_from_world.begin());

  if (const auto error = internal::CheckCameraFields(camera)) {
    // Name the key as the .cameramodel file spells it.
    std::string key = error->key;
    if (key == "model") key = "lensmodel";
    if (key.rfind("rt_cam_from_world", 0) == 0) key.replace(0, 17, "extrinsics");
    throw std::runtime_error(fmt::format("{}: {}: {}", path, key, error->message));
  }
  return camera;
}

void SaveCameraModel(const CameraModel& camera, const std::string& path) {
  if (camera.IsOrthographic()) {
    throw std::runtime_error(fmt::format(
        "{}: camera '{}' is orthographic (an mrcal .cameramodel has no telecentric model)", path,
        camera.name));
  }
  if (const std::string error = camera.Check(); !error.empty()) {
    throw std::runtime_error(fmt::format("{}: {}", path, error));
  }
  mrcal_lensmodel_t lensmodel;
  internal::ParseLensModel(camera.lensmodel, &lensmodel);
  // mrcal's canonical spelling, so that mrcal's Python parser reads the same configuration.
  char name[1024];
  if (!mrcal_lensmodel_name(name, sizeof(name), &lensmodel)) {
    throw std::runtime_error(
        fmt::format("{}: cannot name lens model '{}'", path, camera.lensmodel));
  }

  // The layout mrcal's Python writer uses (keys in this order: libmrcal's parser needs
  // 'lensmodel' before 'intrinsics'), but shortest round-trip decimals instead of its %.10g.
  auto list = [](const auto& values) {
    std::string text = "[";
    for (const double value : values) text += " " + FormatDouble(value) + ",";
    return text + "]";
  };
  std::string out = "# Written by TomoFluid; numbers are exact (shortest round-trip decimals).\n";
  out += "{\n";
  out += fmt::format("    'lensmodel':  '{}',\n\n", name);
  if (mrcal_lensmodel_metadata(&lensmodel).has_core) {
    out += "    # intrinsics are fx,fy,cx,cy,distortion0,distortion1,....\n";
  }
  out += fmt::format("    'intrinsics': {},\n\n", list(camera.intrinsics));
  out += "    # extrinsics are rt_fromref\n";
  out += fmt::format("    'extrinsics': {},\n\n", list(camera.rt_cam_from_world));
  out += fmt::format("    'imagersize': [ {}, {},],\n", camera.width, camera.height);
  out += "}\n";
  WriteFile(path, out);
}

}  // namespace tomofluid::calib
