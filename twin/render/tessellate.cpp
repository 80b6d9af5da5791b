// Primitive tessellation for rendering. Winding is not relied upon: the shader lights both
// faces (leaves are single-sided meshes anyway).
#include <cmath>

#include "twin/render/renderer.hpp"

namespace fiore::twin::render {
namespace {

std::uint32_t addVertex(MeshData& m, double x, double y, double z) {
  m.positions.push_back(static_cast<float>(x));
  m.positions.push_back(static_cast<float>(y));
  m.positions.push_back(static_cast<float>(z));
  return static_cast<std::uint32_t>(m.positions.size() / 3 - 1);
}

void tri(MeshData& m, std::uint32_t a, std::uint32_t b, std::uint32_t c) {
  m.indices.insert(m.indices.end(), {a, b, c});
}

// Surface of revolution about z: rings of (radius, z) pairs, closed by fans at both ends.
MeshData lathe(const std::vector<std::pair<double, double>>& rings, int segments) {
  MeshData m;
  const int n = segments;
  std::vector<std::uint32_t> first;
  for (const auto& [r, z] : rings) {
    first.push_back(static_cast<std::uint32_t>(m.positions.size() / 3));
    for (int i = 0; i < n; ++i) {
      const double a = 2.0 * M_PI * i / n;
      addVertex(m, r * std::cos(a), r * std::sin(a), z);
    }
  }
  for (std::size_t k = 0; k + 1 < rings.size(); ++k)
    for (int i = 0; i < n; ++i) {
      const std::uint32_t a = first[k] + i, b = first[k] + (i + 1) % n;
      const std::uint32_t c = first[k + 1] + i, d = first[k + 1] + (i + 1) % n;
      tri(m, a, b, d);
      tri(m, a, d, c);
    }
  const std::uint32_t bottom = addVertex(m, 0, 0, rings.front().second);
  const std::uint32_t top = addVertex(m, 0, 0, rings.back().second);
  for (int i = 0; i < n; ++i) {
    tri(m, bottom, first.front() + (i + 1) % n, first.front() + i);
    tri(m, top, first.back() + i, first.back() + (i + 1) % n);
  }
  return m;
}

}  // namespace

MeshData boxMesh(const Vec3& size) {
  MeshData m;
  const Vec3 h = size / 2;
  for (int i = 0; i < 8; ++i)
    addVertex(m, (i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z());
  const std::uint32_t f[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                 {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : f) {
    tri(m, q[0], q[1], q[2]);
    tri(m, q[0], q[2], q[3]);
  }
  return m;
}

MeshData cylinderMesh(double radius, double length, int segments) {
  return lathe({{radius, -length / 2}, {radius, length / 2}}, segments);
}

MeshData sphereMesh(double radius, int segments) {
  std::vector<std::pair<double, double>> rings;
  const int nr = segments / 2;
  for (int k = 1; k < nr; ++k) {
    const double a = M_PI * k / nr - M_PI / 2;
    rings.emplace_back(radius * std::cos(a), radius * std::sin(a));
  }
  MeshData m = lathe(rings, segments);
  // The end fans of lathe() sit at the outermost rings; move the two caps to the poles.
  const std::size_t n = m.positions.size() / 3;
  m.positions[3 * (n - 2) + 2] = static_cast<float>(-radius);
  m.positions[3 * (n - 1) + 2] = static_cast<float>(radius);
  return m;
}

MeshData capsuleMesh(double radius, double length, int segments) {
  std::vector<std::pair<double, double>> rings;
  const int nr = segments / 4;
  for (int k = 1; k <= nr; ++k) {
    const double a = -M_PI / 2 + (M_PI / 2) * k / nr;
    rings.emplace_back(radius * std::cos(a), -length / 2 + radius * std::sin(a));
  }
  for (int k = 0; k < nr; ++k) {
    const double a = (M_PI / 2) * k / nr;
    rings.emplace_back(radius * std::cos(a), length / 2 + radius * std::sin(a));
  }
  MeshData m = lathe(rings, segments);
  const std::size_t n = m.positions.size() / 3;
  m.positions[3 * (n - 2) + 2] = static_cast<float>(-length / 2 - radius);
  m.positions[3 * (n - 1) + 2] = static_cast<float>(length / 2 + radius);
  return m;
}

}  // namespace fiore::twin::render
