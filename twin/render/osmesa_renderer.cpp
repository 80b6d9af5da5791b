// Headless renderer on OSMesa (Mesa llvmpipe) with a GL 4.5 core context and GLSL 330.
// Off-screen framebuffer object: RGBA8 colour, R32UI instance ids, 32-bit float depth.
// All meshes share one vertex and one index buffer, each triangle with its face normal on its
// provoking vertex: the lighting that is constant over a face (ambient, sun, the side facing
// the camera) is computed per vertex and passed flat; only the flash term, which falls off with
// the distance to the camera, is evaluated per pixel. Depth-only passes use an empty fragment
// shader. Both faces of open meshes are lit (leaves); closed meshes have their back faces
// culled. One indirect multi-draw per pass, front to back, with each object's matrix, colour
// and id as instanced attributes. The images equal those of the first version (normals from
// screen-space derivatives, all lighting per pixel, one draw per object) within rounding:
// tests/twin/render_test.cpp compares against that version's stored images.
#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>
#include <GL/osmesa.h>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define FIORE_RENDER_SSSE3 1
#endif

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "twin/render/renderer.hpp"

namespace fiore::twin::render {
namespace {

// Shared by the programs: the same expression (and `invariant`) gives the same depth in the
// colour and the depth-only passes.
const char* kVertexShader = R"(#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in mat4 model;  // per object (instanced attributes, locations 2-5)
layout(location = 6) in vec4 color;
layout(location = 7) in uint instanceId;
uniform mat4 viewProj;
uniform vec3 cameraPos;
uniform vec3 sunDir;
uniform float ambient;
uniform float sun;
out vec3 toCam;
flat out vec3 faceNormal;
flat out float faceLit;
flat out vec4 objColor;
flat out uint objId;
invariant gl_Position;
void main() {
  objColor = color;
  objId = instanceId;
  vec4 w = model * vec4(position, 1.0);
  vec3 n = mat3(model) * normal;
  toCam = cameraPos - w.xyz;
  // The camera sees one side of a plane: light that side (the face normal is on every vertex).
  if (dot(n, toCam) < 0.0) n = -n;
  faceNormal = n;
  faceLit = ambient + sun * max(dot(n, -sunDir), 0.0);
  gl_Position = viewProj * w;
}
)";

const char* kDepthVertexShader = R"(#version 330 core
layout(location = 0) in vec3 position;
layout(location = 2) in mat4 model;
uniform mat4 viewProj;
invariant gl_Position;
void main() {
  gl_Position = viewProj * (model * vec4(position, 1.0));
}
)";

// Flash variant: a point light at the camera, (range / d)^2 fall-off, Lambert on the face.
const char* kFlashFragmentShader = R"(#version 330 core
in vec3 toCam;
flat in vec3 faceNormal;
flat in float faceLit;
flat in vec4 objColor;
flat in uint objId;
uniform float flash;
uniform float flashRange;
layout(location = 0) out vec4 fragColor;
layout(location = 1) out uint fragId;
void main() {
  float d2 = max(dot(toCam, toCam), 1e-8);
  float fall = min(1.0, (flashRange * flashRange) / d2);
  float lit = faceLit + flash * max(dot(faceNormal, toCam), 0.0) * inversesqrt(d2) * fall;
  fragColor = vec4(min(objColor.rgb * lit, vec3(1.0)), 1.0);
  fragId = objId;
}
)";

const char* kFlatFragmentShader = R"(#version 330 core
flat in float faceLit;
flat in vec4 objColor;
flat in uint objId;
layout(location = 0) out vec4 fragColor;
layout(location = 1) out uint fragId;
void main() {
  fragColor = vec4(min(objColor.rgb * faceLit, vec3(1.0)), 1.0);
  fragId = objId;
}
)";

const char* kDepthFragmentShader = R"(#version 330 core
void main() {}
)";

GLuint compile(GLenum type, const char* src) {
  const GLuint s = glCreateShader(type);
  glShaderSource(s, 1, &src, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048] = {0};
    glGetShaderInfoLog(s, sizeof log, nullptr, log);
    throw Error(ErrorCode::kInternal, "osmesa renderer", "shader", std::string("compile: ") + log);
  }
  return s;
}

// A program and the uniform locations render() sets (-1 where a program lacks one).
struct Program {
  GLuint id = 0;
  GLint model = -1, viewProj = -1, color = -1, instanceId = -1, cameraPos = -1, sunDir = -1,
        ambient = -1, sun = -1, flash = -1, flashRange = -1;
};

Program link(const char* vsSrc, const char* fsSrc) {
  const GLuint vs = compile(GL_VERTEX_SHADER, vsSrc);
  const GLuint fs = compile(GL_FRAGMENT_SHADER, fsSrc);
  Program p;
  p.id = glCreateProgram();
  glAttachShader(p.id, vs);
  glAttachShader(p.id, fs);
  glLinkProgram(p.id);
  GLint ok = 0;
  glGetProgramiv(p.id, GL_LINK_STATUS, &ok);
  glDeleteShader(vs);
  glDeleteShader(fs);
  if (!ok) {
    char log[2048] = {0};
    glGetProgramInfoLog(p.id, sizeof log, nullptr, log);
    throw Error(ErrorCode::kInternal, "osmesa renderer", "program", std::string("link: ") + log);
  }
  p.model = glGetUniformLocation(p.id, "model");
  p.viewProj = glGetUniformLocation(p.id, "viewProj");
  p.color = glGetUniformLocation(p.id, "color");
  p.instanceId = glGetUniformLocation(p.id, "instanceId");
  p.cameraPos = glGetUniformLocation(p.id, "cameraPos");
  p.sunDir = glGetUniformLocation(p.id, "sunDir");
  p.ambient = glGetUniformLocation(p.id, "ambient");
  p.sun = glGetUniformLocation(p.id, "sun");
  p.flash = glGetUniformLocation(p.id, "flash");
  p.flashRange = glGetUniformLocation(p.id, "flashRange");
  return p;
}

// A mesh: its vertices in the shared vertex buffer (from baseVertex) and ranges of the shared
// index buffer. Flat shading takes a triangle's attributes from its provoking (last) vertex, so
// every triangle gets a vertex of its own there, carrying its face normal; the other two are
// shared, which lets llvmpipe's vertex cache shade about one vertex per triangle instead of
// three. Back faces are culled: `outer` is a closed, consistently wound mesh's triangles turned
// outward (none when the mesh is open); `both` holds every triangle in both windings (same
// provoking vertex), so a culled draw shows each triangle once from either side. Open meshes
// (leaves) always draw `both`; closed ones draw `outer` unless the camera may be inside them or
// their near side may be clipped (then the inside shows).
struct GpuMesh {
  GLint baseVertex = 0;
  GLuint outerFirst = 0, bothFirst = 0;  // in indices
  GLsizei outerCount = 0, bothCount = 0;
  Vec3 centre = Vec3::Zero();  // bounding sphere, mesh frame (view-frustum culling)
  double radius = 0;
  int coarser = -1;  // level of detail (setLevelOfDetail)
  double featureSize = 0, maxPixels = 0;
};

// True when every directed edge of the triangles occurs once and its reverse once: a closed
// surface with consistent winding. *outward: the winding is counter-clockwise seen from
// outside (positive signed volume).
bool closedAndOriented(const MeshData& m, bool* outward) {
  std::vector<std::pair<std::uint64_t, int>> edges;
  edges.reserve(m.indices.size());
  for (std::size_t t = 0; t < m.indices.size(); t += 3)
    for (int k = 0; k < 3; ++k) {
      const std::uint64_t a = m.indices[t + k], b = m.indices[t + (k + 1) % 3];
      if (a == b) return false;
      edges.emplace_back(a < b ? (a << 32 | b) : (b << 32 | a), a < b ? 1 : -1);
    }
  std::sort(edges.begin(), edges.end());
  for (std::size_t i = 0; i < edges.size(); i += 2)
    if (i + 1 >= edges.size() || edges[i].first != edges[i + 1].first ||
        edges[i].second + edges[i + 1].second != 0 ||
        (i + 2 < edges.size() && edges[i + 2].first == edges[i].first))
      return false;
  double volume = 0;
  auto v = [&](std::uint32_t i) {
    return Vec3(m.positions[3 * i], m.positions[3 * i + 1], m.positions[3 * i + 2]);
  };
  for (std::size_t t = 0; t < m.indices.size(); t += 3)
    volume += v(m.indices[t]).dot(v(m.indices[t + 1]).cross(v(m.indices[t + 2])));
  if (volume == 0) return false;
  *outward = volume > 0;
  return true;
}

struct Object {
  int mesh = 0;
  float rgba[4] = {1, 1, 1, 1};
  std::uint32_t id = 0;
  float model[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  Vec3 centre = Vec3::Zero();  // bounding-sphere centre in map
  bool visible = true;
};

void toGl(const Eigen::Matrix4d& m, float* out) {
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r)
      out[4 * c + r] = static_cast<float>(m(r, c));
}

// RGBA rows (bottom-up, as glReadPixels gives them) to top-down RGB. Portable version: four
// pixels per step through 64-bit words (little-endian: pixel bytes R G B A in memory order).
void packRgbPortable(const std::uint8_t* rgba, int W, int H, std::uint8_t* rgb) {
  static_assert(std::endian::native == std::endian::little, "byte packing assumes little-endian");
  for (int r = 0; r < H; ++r) {
    const std::uint8_t* src = rgba + static_cast<std::size_t>(H - 1 - r) * W * 4;
    std::uint8_t* dst = rgb + static_cast<std::size_t>(r) * W * 3;
    int x = 0;
    for (; x + 4 <= W; x += 4) {
      std::uint64_t a = 0, b = 0;
      std::memcpy(&a, src + 4 * x, 8);
      std::memcpy(&b, src + 4 * x + 8, 8);
      const std::uint64_t lo = (a & 0xFFFFFFull) | ((a >> 8) & 0xFFFFFF000000ull) | (b << 48);
      const auto hi =
          static_cast<std::uint32_t>(((b >> 16) & 0xFFull) | ((b >> 24) & 0xFFFFFF00ull));
      std::memcpy(dst + 3 * x, &lo, 8);
      std::memcpy(dst + 3 * x + 8, &hi, 4);
    }
    for (; x < W; ++x)
      for (int k = 0; k < 3; ++k)
        dst[3 * x + k] = src[4 * x + k];
  }
}

#ifdef FIORE_RENDER_SSSE3
// SSSE3: one byte shuffle per four pixels (about 3x the portable version at 1280x720).
__attribute__((target("ssse3"))) void packRgbSsse3(const std::uint8_t* rgba, int W, int H,
                                                   std::uint8_t* rgb) {
  const __m128i shuffle = _mm_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1);
  for (int r = 0; r < H; ++r) {
    const std::uint8_t* src = rgba + static_cast<std::size_t>(H - 1 - r) * W * 4;
    std::uint8_t* dst = rgb + static_cast<std::size_t>(r) * W * 3;
    int x = 0;
    // Each 16-byte store writes 12 pixel bytes and 4 that the next step overwrites; stop
    // while the store stays inside the row.
    for (; x + 6 <= W; x += 4) {
      const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + 4 * x));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + 3 * x), _mm_shuffle_epi8(v, shuffle));
    }
    for (; x < W; ++x)
      for (int k = 0; k < 3; ++k)
        dst[3 * x + k] = src[4 * x + k];
  }
}

#endif

void packRgb(const std::uint8_t* rgba, int W, int H, std::uint8_t* rgb) {
#ifdef FIORE_RENDER_SSSE3
  static const bool ssse3 = __builtin_cpu_supports("ssse3");
  if (ssse3) {
    packRgbSsse3(rgba, W, H, rgb);
    return;
  }
#endif
  packRgbPortable(rgba, W, H, rgb);
}

// Per-object vertex attributes (divisor 1) and the indirect draw command of GL 4.3.
struct Instance {
  float model[16];
  float rgba[4];
  std::uint32_t id;
  std::uint32_t pad[3];
};
struct Command {
  GLuint count, instanceCount, firstIndex;
  GLint baseVertex;
  GLuint baseInstance;
};

class OsmesaRenderer final : public Renderer {
 public:
  OsmesaRenderer() {
    const int attribs[] = {OSMESA_FORMAT,
                           OSMESA_RGBA,
                           OSMESA_DEPTH_BITS,
                           24,
                           OSMESA_PROFILE,
                           OSMESA_CORE_PROFILE,
                           OSMESA_CONTEXT_MAJOR_VERSION,
                           4,
                           OSMESA_CONTEXT_MINOR_VERSION,
                           5,
                           0};
    ctx_ = OSMesaCreateContextAttribs(attribs, nullptr);
    if (!ctx_)
      throw Error(ErrorCode::kInternal, "osmesa renderer", "context",
                  "OSMesaCreateContextAttribs failed (GL 4.5 core)");
    makeCurrent();
    const GLubyte* r = glGetString(GL_RENDERER);
    // NULL here means the gl* symbols resolve to a non-OSMesa libGL (see TOOLCHAIN.md).
    if (!r)
      throw Error(ErrorCode::kInternal, "osmesa renderer", "GL_RENDERER",
                  "glGetString returned NULL: libGL linked before libOSMesa?");
    description_ = reinterpret_cast<const char*>(r);
    flashProgram_ = link(kVertexShader, kFlashFragmentShader);
    flatProgram_ = link(kVertexShader, kFlatFragmentShader);
    depthProgram_ = link(kDepthVertexShader, kDepthFragmentShader);
    glGenVertexArrays(1, &vao_);
    glBindVertexArray(vao_);
    glGenBuffers(1, &vbo_);
    glBindBuffer(GL_ARRAY_BUFFER, vbo_);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float), nullptr);
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float),
                          reinterpret_cast<const void*>(3 * sizeof(float)));
    // Per-object attributes from the instance buffer, one record per draw (baseInstance).
    glGenBuffers(1, &ebo_);
    glGenBuffers(1, &instanceBuffer_);
    glGenBuffers(1, &indirectBuffer_);
    glBindBuffer(GL_ARRAY_BUFFER, instanceBuffer_);
    const GLsizei stride = sizeof(Instance);
    for (int c = 0; c < 4; ++c) {
      glEnableVertexAttribArray(2 + c);
      glVertexAttribPointer(
          2 + c, 4, GL_FLOAT, GL_FALSE, stride,
          reinterpret_cast<const void*>(offsetof(Instance, model) + 4 * c * sizeof(float)));
      glVertexAttribDivisor(2 + c, 1);
    }
    glEnableVertexAttribArray(6);
    glVertexAttribPointer(6, 4, GL_FLOAT, GL_FALSE, stride,
                          reinterpret_cast<const void*>(offsetof(Instance, rgba)));
    glVertexAttribDivisor(6, 1);
    glEnableVertexAttribArray(7);
    glVertexAttribIPointer(7, 1, GL_UNSIGNED_INT, stride,
                           reinterpret_cast<const void*>(offsetof(Instance, id)));
    glVertexAttribDivisor(7, 1);
    glBindBuffer(GL_ARRAY_BUFFER, 0);
    glBindVertexArray(0);
  }

  ~OsmesaRenderer() override {
    if (OSMesaMakeCurrent(ctx_, dummy_, GL_UNSIGNED_BYTE, 4, 4)) {
      glDeleteVertexArrays(1, &vao_);
      glDeleteBuffers(1, &vbo_);
      glDeleteBuffers(1, &ebo_);
      glDeleteBuffers(1, &instanceBuffer_);
      glDeleteBuffers(1, &indirectBuffer_);
      releaseTargets();
      for (const Program* p : {&flashProgram_, &flatProgram_, &depthProgram_})
        if (p->id) glDeleteProgram(p->id);
    }
    OSMesaDestroyContext(ctx_);
  }

  int addMesh(const MeshData& mesh) override {
    if (mesh.indices.empty() || mesh.indices.size() % 3 != 0 || mesh.positions.size() % 3 != 0)
      throw Error(ErrorCode::kInvalidArgument, "osmesa renderer", "mesh",
                  "needs whole triangles and xyz positions");
    const std::size_t nv = mesh.positions.size() / 3;
    for (auto i : mesh.indices)
      if (i >= nv)
        throw Error(ErrorCode::kInvalidArgument, "osmesa renderer", "mesh", "index out of range");
    auto vertex = [&](std::uint32_t i) {
      return Vec3(mesh.positions[3 * i], mesh.positions[3 * i + 1], mesh.positions[3 * i + 2]);
    };
    GpuMesh g;
    bool outward = true;
    const bool closed = closedAndOriented(mesh, &outward);
    // Vertices: the mesh's own (normal unset), then duplicates where a triangle finds all
    // three of its vertices already provoking for others.
    g.baseVertex = static_cast<GLint>(vertices_.size() / 6);
    std::vector<float> local;
    local.reserve(nv * 6 + mesh.indices.size() * 2);
    for (std::size_t i = 0; i < nv; ++i)
      local.insert(local.end(), {mesh.positions[3 * i], mesh.positions[3 * i + 1],
                                 mesh.positions[3 * i + 2], 0.0f, 0.0f, 0.0f});
    std::vector<char> owned(nv, 0);
    std::vector<std::uint32_t> tris;  // provoking vertex last, wound outward when closed
    tris.reserve(mesh.indices.size());
    const bool flip = closed && !outward;
    // An open mesh draws every triangle in both windings anyway: a triangle the mesh already
    // lists in the other winding (double-sided leaves) would only be drawn twice over.
    std::vector<std::array<std::uint32_t, 3>> seen;
    if (!closed) seen.reserve(mesh.indices.size() / 3);
    for (std::size_t t = 0; t < mesh.indices.size(); t += 3) {
      std::uint32_t v[3] = {mesh.indices[t], mesh.indices[t + 1], mesh.indices[t + 2]};
      if (!closed) {
        std::array<std::uint32_t, 3> key{v[0], v[1], v[2]};
        std::sort(key.begin(), key.end());
        if (std::find(seen.begin(), seen.end(), key) != seen.end()) continue;
        seen.push_back(key);
      }
      if (flip) std::swap(v[1], v[2]);
      const Vec3 a = vertex(v[0]), b = vertex(v[1]), c = vertex(v[2]);
      const Vec3 cr = (b - a).cross(c - a);
      // A degenerate triangle covers no pixel; any unit normal will do.
      const Vec3 nrm = cr.norm() > 0 ? Vec3(cr.normalized()) : Vec3(Vec3::UnitZ());
      // Rotate (keeps the winding) so that an unowned vertex comes last; else duplicate one.
      int k = 2;
      while (k >= 0 && owned[v[k]])
        --k;
      std::uint32_t tri[3];
      if (k >= 0) {
        tri[0] = v[(k + 1) % 3];
        tri[1] = v[(k + 2) % 3];
        tri[2] = v[k];
        owned[v[k]] = 1;
      } else {
        tri[0] = v[0];
        tri[1] = v[1];
        tri[2] = static_cast<std::uint32_t>(local.size() / 6);
        local.insert(local.end(),
                     {local[6 * v[2]], local[6 * v[2] + 1], local[6 * v[2] + 2], 0.0f, 0.0f, 0.0f});
        owned.push_back(1);
      }
      for (int j = 0; j < 3; ++j)
        local[6 * tri[2] + 3 + j] = static_cast<float>(nrm[j]);
      tris.insert(tris.end(), tri, tri + 3);
    }
    vertices_.insert(vertices_.end(), local.begin(), local.end());
    const GLsizei count = static_cast<GLsizei>(tris.size());
    // Indices laid out [outward][reversed] for a closed mesh, so `both` spans the two; the
    // reversed copy swaps the first two vertices and keeps the provoking one.
    g.bothFirst = static_cast<GLuint>(indices_.size());
    g.bothCount = 2 * count;
    if (closed) {
      g.outerFirst = g.bothFirst;
      g.outerCount = count;
    }
    indices_.insert(indices_.end(), tris.begin(), tris.end());
    for (std::size_t t = 0; t < tris.size(); t += 3)
      indices_.insert(indices_.end(), {tris[t + 1], tris[t], tris[t + 2]});
    geometryDirty_ = true;
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
    for (std::size_t i = 0; i < nv; ++i) {
      const Eigen::Vector3f p(mesh.positions[3 * i], mesh.positions[3 * i + 1],
                              mesh.positions[3 * i + 2]);
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    g.centre = (0.5f * (lo + hi)).cast<double>();
    for (std::size_t i = 0; i < nv; ++i)
      g.radius = std::max(g.radius, (vertex(static_cast<std::uint32_t>(i)) - g.centre).norm());
    meshes_.push_back(g);
    return static_cast<int>(meshes_.size()) - 1;
  }

  int addObject(int mesh, const Vec4& rgba, std::uint32_t instanceId) override {
    if (mesh < 0 || mesh >= static_cast<int>(meshes_.size()))
      throw Error(ErrorCode::kInvalidArgument, "osmesa renderer", "object", "unknown mesh handle");
    Object o;
    o.mesh = mesh;
    for (int i = 0; i < 4; ++i)
      o.rgba[i] = static_cast<float>(rgba[i]);
    o.id = instanceId;
    objects_.push_back(o);
    return static_cast<int>(objects_.size()) - 1;
  }

  void setPose(int object, const Pose& X) override {
    Object& o = objects_.at(static_cast<std::size_t>(object));
    toGl(X.matrix(), o.model);
    o.centre = X * meshes_[static_cast<std::size_t>(o.mesh)].centre;
  }
  void setVisible(int object, bool visible) override {
    objects_.at(static_cast<std::size_t>(object)).visible = visible;
  }
  int objectCount() const override { return static_cast<int>(objects_.size()); }
  void setLevelOfDetail(int mesh, int coarser, double featureSize, double maxPixels) override {
    const int n = static_cast<int>(meshes_.size());
    if (mesh < 0 || mesh >= n || coarser < 0 || coarser >= n || coarser == mesh ||
        !(featureSize > 0) || !(maxPixels >= 0))
      throw Error(ErrorCode::kInvalidArgument, "osmesa renderer", "level of detail",
                  "needs two distinct known meshes, a positive feature size and pixels >= 0");
    GpuMesh& m = meshes_[static_cast<std::size_t>(mesh)];
    m.coarser = coarser;
    m.featureSize = featureSize;
    m.maxPixels = maxPixels;
  }
  std::string description() const override { return description_; }

  void render(const View& view, Frame& frame, bool color, bool depth, bool ids) override {
    const CameraIntrinsics& K = view.intrinsics;
    if (K.width <= 0 || K.height <= 0 || K.fx <= 0 || K.fy <= 0 || view.nearClip <= 0 ||
        view.farClip <= view.nearClip)
      throw Error(ErrorCode::kInvalidArgument, "osmesa renderer", "view",
                  "needs positive size, focal lengths and 0 < near < far");
    makeCurrent();
    ensureTargets(K.width, K.height);
    uploadGeometry();
    const int W = K.width, H = K.height;
    const double n = view.nearClip, f = view.farClip;
    // Pinhole projection with (cx, cy) from the top-left corner onto GL's bottom-up window.
    Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
    P(0, 0) = 2.0 * K.fx / W;
    P(0, 2) = 1.0 - 2.0 * K.cx / W;
    P(1, 1) = 2.0 * K.fy / H;
    P(1, 2) = 2.0 * K.cy / H - 1.0;
    P(2, 2) = -(f + n) / (f - n);
    P(2, 3) = -2.0 * f * n / (f - n);
    P(3, 2) = -1.0;
    // Optical (x right, y down, z forward) to GL eye (x right, y up, z backward).
    Eigen::Matrix4d flip = Eigen::Matrix4d::Identity();
    flip(1, 1) = -1.0;
    flip(2, 2) = -1.0;
    const Eigen::Matrix4d VP = P * flip * view.X_Map_Optical.inverse().matrix();
    float vp[16];
    toGl(VP, vp);

    glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
    glViewport(0, 0, W, H);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glEnable(GL_CULL_FACE);  // see GpuMesh
    glCullFace(GL_BACK);
    glFrontFace(GL_CCW);
    // Only the attachments asked for are written (a depth-only pass writes no colour).
    const GLenum bufs[2] = {color ? GLenum(GL_COLOR_ATTACHMENT0) : GLenum(GL_NONE),
                            ids ? GLenum(GL_COLOR_ATTACHMENT1) : GLenum(GL_NONE)};
    glDrawBuffers(2, bufs);
    const float bg[4] = {static_cast<float>(view.background.x()),
                         static_cast<float>(view.background.y()),
                         static_cast<float>(view.background.z()), 1.0f};
    const GLuint zero[4] = {0, 0, 0, 0};
    const float one = 1.0f;
    if (color) glClearBufferfv(GL_COLOR, 0, bg);
    if (ids) glClearBufferuiv(GL_COLOR, 1, zero);
    glClearBufferfv(GL_DEPTH, 0, &one);

    const Lighting& L = view.lighting;
    const Program& prog = !(color || ids) ? depthProgram_
                          : L.flash > 0   ? flashProgram_
                                          : flatProgram_;
    glUseProgram(prog.id);
    glUniformMatrix4fv(prog.viewProj, 1, GL_FALSE, vp);
    if (&prog != &depthProgram_) {
      const Vec3 c = view.X_Map_Optical.translation();
      glUniform3f(prog.cameraPos, static_cast<float>(c.x()), static_cast<float>(c.y()),
                  static_cast<float>(c.z()));
      const Vec3 sd = L.sunDirection.normalized();
      glUniform3f(prog.sunDir, static_cast<float>(sd.x()), static_cast<float>(sd.y()),
                  static_cast<float>(sd.z()));
      glUniform1f(prog.ambient, static_cast<float>(L.ambient));
      glUniform1f(prog.sun, static_cast<float>(L.sun));
      if (prog.flash >= 0) glUniform1f(prog.flash, static_cast<float>(L.flash));
      if (prog.flashRange >= 0) glUniform1f(prog.flashRange, static_cast<float>(L.flashRange));
    }
    // View-frustum culling with bounding spheres: the eye-in-hand camera sees a plant or two
    // up close; looking down an aisle it sees half the greenhouse.
    const Pose X_Opt_Map = view.X_Map_Optical.inverse();
    const Vec3 planes[4] = {
        Vec3(1, 0, K.cx / K.fx).normalized(), Vec3(-1, 0, (W - K.cx) / K.fx).normalized(),
        Vec3(0, 1, K.cy / K.fy).normalized(), Vec3(0, -1, (H - K.cy) / K.fy).normalized()};
    order_.clear();
    for (std::size_t i = 0; i < objects_.size(); ++i) {
      const Object& o = objects_[i];
      if (!o.visible) continue;
      const GpuMesh& m = meshes_[static_cast<std::size_t>(o.mesh)];
      const Vec3 p = X_Opt_Map * o.centre;
      if (p.z() < n - m.radius || p.z() > f + m.radius) continue;
      bool outside = false;
      for (const Vec3& pl : planes)
        outside = outside || pl.dot(p) < -m.radius;
      if (!outside) order_.emplace_back(p.z() - m.radius, static_cast<int>(i));
    }
    // Front to back: llvmpipe tests depth before shading, so occluded floor and walls drawn
    // last cost little (the renderer is fill-bound at 1280x720).
    std::sort(order_.begin(), order_.end());
    // Closed meshes farther than this from the camera (beyond their bounding sphere) lie wholly
    // beyond the near plane, camera outside: their back faces are hidden and culled.
    const double nearReach = n * std::sqrt(1.0 + std::pow(std::max(K.cx, W - K.cx) / K.fx, 2) +
                                           std::pow(std::max(K.cy, H - K.cy) / K.fy, 2));
    const Vec3 eye = view.X_Map_Optical.translation();
    const double focal = std::max(K.fx, K.fy);
    // One multi-draw for all objects, in order: llvmpipe pays a state update per draw whose
    // uniforms changed (~4 us), so each object's matrix, colour and id come from the instance
    // buffer, and the draws differ only in their ranges.
    instances_.resize(order_.size());
    commands_.resize(order_.size());
    for (std::size_t k = 0; k < order_.size(); ++k) {
      const Object& o = objects_[static_cast<std::size_t>(order_[k].second)];
      const GpuMesh* exact = &meshes_[static_cast<std::size_t>(o.mesh)];
      const double reach = (o.centre - eye).norm();
      // Level of detail from the nearest point of the exact mesh's bounding sphere.
      const double dist = std::max(reach - exact->radius, n);
      const GpuMesh* lod = exact;
      for (int guard = 0;
           lod->coarser >= 0 && guard < 8 && focal * lod->featureSize < lod->maxPixels * dist;
           ++guard)
        lod = &meshes_[static_cast<std::size_t>(lod->coarser)];
      const GpuMesh& m = *lod;
      const bool outer = m.outerCount > 0 && reach > exact->radius + nearReach;
      Instance& in = instances_[k];
      std::memcpy(in.model, o.model, sizeof in.model);
      std::memcpy(in.rgba, o.rgba, sizeof in.rgba);
      in.id = o.id;
      commands_[k] = {static_cast<GLuint>(outer ? m.outerCount : m.bothCount), 1,
                      outer ? m.outerFirst : m.bothFirst, m.baseVertex, static_cast<GLuint>(k)};
    }
    glBindVertexArray(vao_);
    if (!commands_.empty()) {
      glBindBuffer(GL_ARRAY_BUFFER, instanceBuffer_);
      glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(instances_.size() * sizeof(Instance)),
                   instances_.data(), GL_STREAM_DRAW);
      glBindBuffer(GL_ARRAY_BUFFER, 0);
      glBindBuffer(GL_DRAW_INDIRECT_BUFFER, indirectBuffer_);
      glBufferData(GL_DRAW_INDIRECT_BUFFER,
                   static_cast<GLsizeiptr>(commands_.size() * sizeof(Command)), commands_.data(),
                   GL_STREAM_DRAW);
      glMultiDrawElementsIndirect(GL_TRIANGLES, GL_UNSIGNED_INT, nullptr,
                                  static_cast<GLsizei>(commands_.size()), 0);
      glBindBuffer(GL_DRAW_INDIRECT_BUFFER, 0);
    }
    glBindVertexArray(0);

    frame.width = W;
    frame.height = H;
    const std::size_t np = static_cast<std::size_t>(W) * H;
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    if (color) {
      // RGBA is the renderbuffer's own layout: Mesa copies it without its generic conversion
      // path (which allocates a temporary image per call); RGB packing happens here.
      scratch8_.resize(np * 4);
      glReadBuffer(GL_COLOR_ATTACHMENT0);
      glReadPixels(0, 0, W, H, GL_RGBA, GL_UNSIGNED_BYTE, scratch8_.data());
      frame.rgb.resize(np * 3);
      packRgb(scratch8_.data(), W, H, frame.rgb.data());
    }
    if (ids) {
      scratch32_.resize(np);
      glReadBuffer(GL_COLOR_ATTACHMENT1);
      glReadPixels(0, 0, W, H, GL_RED_INTEGER, GL_UNSIGNED_INT, scratch32_.data());
      frame.ids.resize(np);
      for (int r = 0; r < H; ++r)
        std::memcpy(&frame.ids[static_cast<std::size_t>(r) * W],
                    &scratch32_[static_cast<std::size_t>(H - 1 - r) * W],
                    static_cast<std::size_t>(W) * 4);
    }
    if (depth) {
      scratchF_.resize(np);
      glReadPixels(0, 0, W, H, GL_DEPTH_COMPONENT, GL_FLOAT, scratchF_.data());
      frame.depth.resize(np);
      // Window depth d in [0, 1] back to eye z: z = f n / (f - (f - n) d).
      const double fn = f * n, fmn = f - n;
      for (int r = 0; r < H; ++r) {
        const float* src = &scratchF_[static_cast<std::size_t>(H - 1 - r) * W];
        float* dst = &frame.depth[static_cast<std::size_t>(r) * W];
        for (int x = 0; x < W; ++x) {
          const double d = src[x];
          dst[x] = d >= 1.0 ? 0.0f : static_cast<float>(fn / (f - fmn * d));
        }
      }
    }
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    const GLenum err = glGetError();
    if (err != GL_NO_ERROR)
      throw Error(ErrorCode::kInternal, "osmesa renderer", "render",
                  "GL error " + std::to_string(err));
  }

 private:
  void makeCurrent() {
    if (!OSMesaMakeCurrent(ctx_, dummy_, GL_UNSIGNED_BYTE, 4, 4))
      throw Error(ErrorCode::kInternal, "osmesa renderer", "context", "OSMesaMakeCurrent failed");
  }

  // The buffers grow when meshes are added (scene upload, runtime obstacles): one upload of
  // each at the next render.
  void uploadGeometry() {
    if (!geometryDirty_) return;
    glBindBuffer(GL_ARRAY_BUFFER, vbo_);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertices_.size() * sizeof(float)),
                 vertices_.data(), GL_STATIC_DRAW);
    glBindBuffer(GL_ARRAY_BUFFER, 0);
    glBindVertexArray(vao_);  // the element buffer binding is VAO state
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, ebo_);
    glBufferData(GL_ELEMENT_ARRAY_BUFFER,
                 static_cast<GLsizeiptr>(indices_.size() * sizeof(std::uint32_t)), indices_.data(),
                 GL_STATIC_DRAW);
    glBindVertexArray(0);
    geometryDirty_ = false;
  }

  // One framebuffer per resolution, kept: colour and depth streams alternate every capture and
  // reallocating ~10 MB of renderbuffers each time costs more than drawing.
  struct Target {
    int w = 0, h = 0;
    GLuint fbo = 0, color = 0, id = 0, depth = 0;
  };

  void releaseTargets() {
    for (auto& t : targets_) {
      glDeleteFramebuffers(1, &t.fbo);
      glDeleteRenderbuffers(1, &t.color);
      glDeleteRenderbuffers(1, &t.id);
      glDeleteRenderbuffers(1, &t.depth);
    }
    targets_.clear();
  }

  void ensureTargets(int W, int H) {
    for (const auto& t : targets_)
      if (t.w == W && t.h == H) {
        fbo_ = t.fbo;
        return;
      }
    if (targets_.size() >= 4) releaseTargets();
    Target t;
    t.w = W;
    t.h = H;
    glGenFramebuffers(1, &t.fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, t.fbo);
    auto rb = [&](GLenum fmt, GLenum attach) {
      GLuint id = 0;
      glGenRenderbuffers(1, &id);
      glBindRenderbuffer(GL_RENDERBUFFER, id);
      glRenderbufferStorage(GL_RENDERBUFFER, fmt, W, H);
      glFramebufferRenderbuffer(GL_FRAMEBUFFER, attach, GL_RENDERBUFFER, id);
      return id;
    };
    t.color = rb(GL_RGBA8, GL_COLOR_ATTACHMENT0);
    t.id = rb(GL_R32UI, GL_COLOR_ATTACHMENT1);
    t.depth = rb(GL_DEPTH_COMPONENT32F, GL_DEPTH_ATTACHMENT);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw Error(ErrorCode::kInternal, "osmesa renderer", "framebuffer", "incomplete");
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    targets_.push_back(t);
    fbo_ = t.fbo;
  }

  OSMesaContext ctx_ = nullptr;
  unsigned char dummy_[4 * 4 * 4] = {0};
  std::string description_;
  Program flashProgram_, flatProgram_, depthProgram_;
  GLuint vao_ = 0, vbo_ = 0, ebo_ = 0, instanceBuffer_ = 0, indirectBuffer_ = 0;
  std::vector<Instance> instances_;  // per draw, in draw order (reused)
  std::vector<Command> commands_;
  std::vector<float> vertices_;         // x y z nx ny nz (see GpuMesh)
  std::vector<std::uint32_t> indices_;  // three per triangle, provoking vertex last
  bool geometryDirty_ = false;
  std::vector<GpuMesh> meshes_;
  std::vector<Object> objects_;
  std::vector<std::pair<double, int>> order_;  // draw order scratch (reused)
  std::vector<Target> targets_;
  GLuint fbo_ = 0;
  std::vector<std::uint8_t> scratch8_;
  std::vector<std::uint32_t> scratch32_;
  std::vector<float> scratchF_;
};

}  // namespace

std::unique_ptr<Renderer> makeOsmesaRenderer() {
  return std::make_unique<OsmesaRenderer>();
}

}  // namespace fiore::twin::render
