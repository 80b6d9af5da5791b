#pragma once
// Renderer interface of the twin: triangle meshes placed in the map frame, drawn through a
// pinhole camera given by its optical frame (z forward, x right, y down) and intrinsics.
// Outputs are top-down rows: RGB8 colour, metric depth along the optical axis (0 = nothing
// within the clip range) and per-pixel instance ids (0 = background). Implementations:
// OSMesa (headless, makeOsmesaRenderer).

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/geometry.hpp"
#include "core/robot_interface.hpp"

namespace fiore::twin::render {

struct MeshData {
  std::vector<float> positions;        // x y z per vertex, in the object's frame
  std::vector<std::uint32_t> indices;  // three per triangle
};

struct Lighting {
  double ambient = 0.25;                     // uniform term, [0, 1]
  double sun = 0.6;                          // directional light from above (greenhouse roof)
  Vec3 sunDirection = Vec3(0.3, 0.2, -1.0);  // direction the light travels, map frame
  double flash = 0.0;                        // point light at the camera, [0, 1]
  double flashRange = 1.0;                   // m: flash falls off as (range / d)^2 beyond this
};

struct View {
  Pose X_Map_Optical = Pose::Identity();
  CameraIntrinsics intrinsics;
  double nearClip = 0.05, farClip = 10.0;
  Lighting lighting;
  Vec3 background = Vec3(0.80, 0.86, 0.92);  // sky / greenhouse film
};

struct Frame {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;   // top-down, 3 bytes per pixel
  std::vector<float> depth;        // top-down, m; 0 = no surface
  std::vector<std::uint32_t> ids;  // top-down instance ids
};

class Renderer {
 public:
  virtual ~Renderer() = default;
  // Returns a handle for addObject. Throws fiore::Error(kInvalidArgument) on bad data.
  virtual int addMesh(const MeshData& mesh) = 0;
  virtual int addObject(int mesh, const Vec4& rgba, std::uint32_t instanceId) = 0;
  virtual void setPose(int object, const Pose& X_Map_Object) = 0;
  virtual void setVisible(int object, bool visible) = 0;
  virtual int objectCount() const = 0;
  // Level of detail: objects of `mesh` whose feature (e.g. a cylinder's radius, m) projects
  // smaller than maxPixels, seen from the nearest point of the mesh's bounding sphere, are
  // drawn with `coarser` (same frame and bounds; it may have a coarser level of its own).
  // Renderers may ignore it (always exact). Throws kInvalidArgument for unknown handles.
  virtual void setLevelOfDetail(int mesh, int coarser, double featureSize, double maxPixels) {
    (void)mesh;
    (void)coarser;
    (void)featureSize;
    (void)maxPixels;
  }
  // Renders what `what` asks for into frame (resized as needed; allocation-free when sizes
  // repeat). Throws fiore::Error(kInternal) when the GL context fails.
  virtual void render(const View& view, Frame& frame, bool color, bool depth, bool ids) = 0;
  virtual std::string description() const = 0;  // e.g. GL renderer string
};

// Headless OSMesa (llvmpipe) renderer with a GL 4.5 core context. Throws fiore::Error(kInternal)
// when no context can be created.
std::unique_ptr<Renderer> makeOsmesaRenderer();

// Tessellation of URDF primitives (16 segments around) in the shape's own frame.
MeshData boxMesh(const Vec3& size);
MeshData cylinderMesh(double radius, double length, int segments = 16);
MeshData sphereMesh(double radius, int segments = 16);
MeshData capsuleMesh(double radius, double length, int segments = 16);

}  // namespace fiore::twin::render
