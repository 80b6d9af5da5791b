#pragma once
// Triangle meshes read from OBJ or STL (ASCII and binary). Loaded once per file and shared.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace fiore {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;                // in the mesh file's frame, scaled
  std::vector<std::array<std::uint32_t, 3>> triangles;  // counter-clockwise seen from outside
  std::string sourcePath;

  Eigen::Vector3d boundsMin() const;
  Eigen::Vector3d boundsMax() const;
};

// Reads .obj / .stl (case-insensitive extension). `scale` multiplies every vertex.
// Throws fiore::Error: kUnknownMesh (missing file, unknown extension, no triangles),
// kParseError (malformed content, index out of range; the message names the line or facet),
// kInvalidArgument (a zero or non-finite scale factor). A negative scale product (mirroring)
// swaps two corners of every triangle so the winding stays outward. STL corners that are
// bit-identical are welded into shared vertices. Binary STL is detected by its size
// (84 + 50 * facets), not by a "solid" prefix. Reads the file every call; Model loading caches.
// boundsMin()/boundsMax() of an empty mesh are zero.
std::shared_ptr<const TriangleMesh> loadMesh(const std::string& path,
                                             const Eigen::Vector3d& scale = {1, 1, 1});

// Writes a Wavefront OBJ (used by the world generator for plant parts).
void writeObj(const TriangleMesh& mesh, const std::string& path);

}  // namespace fiore
