#pragma once
// The twin's eye-in-hand RGB-D camera: renders the twin's scene through a Renderer (OSMesa by
// default) at the colour and depth streams' own resolutions, intrinsics and optical frames
// (robots' CameraParameters), lit per the world spec, with the depth noise model applied.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/robot_interface.hpp"
#include "twin/render/renderer.hpp"
#include "twin/twin.hpp"

namespace fiore::twin {

struct CameraOptions {
  bool depthNoise = true;   // sigma(z), dropouts and quantisation of the camera file
  std::uint64_t seed = 7;   // own stream: rendering never perturbs the physics noise
  bool instanceIds = true;  // render ids with every capture (evaluation only; costs ~15 %)
};

class TwinCamera {
 public:
  // renderer: null = a new OSMesa renderer. Throws fiore::Error(kInternal) without GL.
  explicit TwinCamera(Twin& twin, std::unique_ptr<render::Renderer> renderer = nullptr,
                      const CameraOptions& options = {});
  ~TwinCamera();
  TwinCamera(const TwinCamera&) = delete;
  TwinCamera& operator=(const TwinCamera&) = delete;

  CameraIntrinsics colorIntrinsics() const;
  CameraIntrinsics depthIntrinsics() const;

  // Colour + depth from the robot's current optical frames, stamped with twin time.
  RgbdImage capture();
  // Same, into a caller-kept image: its buffers are reused (no per-frame allocation).
  void capture(RgbdImage& image);
  // Instance ids of the last capture's colour image (0 = background; empty when
  // CameraOptions::instanceIds is off); evaluation only.
  const std::vector<std::uint32_t>& lastInstanceIds() const;

  // Renders an arbitrary view (CLI, tests). Depth gets the noise model when `noisy`.
  void renderView(const Pose& X_Map_Optical, const CameraIntrinsics& K, double nearClip,
                  double farClip, render::Frame& frame, bool color, bool depth, bool ids,
                  bool noisy);

  // Instance names by id (index 0 = "" background), e.g. "b0_p03_f1", "fiore_mm/blade".
  const std::vector<std::string>& instanceNames() const;
  std::uint32_t instanceId(const std::string& name) const;  // 0 when unknown
  render::Lighting lighting(bool* flashUsed = nullptr) const;
  const render::Renderer& renderer() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fiore::twin
