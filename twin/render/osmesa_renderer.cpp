// Headless renderer on OSMesa (Mesa llvmpipe) with a GL 4.5 core context and GLSL 330.
// Off-screen framebuffer object: RGBA8 colour, R32UI instance ids, 32-bit float depth.
// Normals come from screen-space derivatives, so meshes need positions only; both faces are
// lit (leaves are open surfaces).
#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>
#include <GL/osmesa.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "twin/render/renderer.hpp"

namespace fiore::twin::render {
namespace {

const char* kVertexShader = R"(#version 330 core
layout(location = 0) in vec3 position;
uniform mat4 model;
uniform mat4 viewProj;
out vec3 worldPos;
void main() {
  vec4 w = model * vec4(position, 1.0);
  worldPos = w.xyz;
  gl_Position = viewProj * w;
}
)";

const char* kFragmentShader = R"(#version 330 core
in vec3 worldPos;
uniform vec4 color;
uniform uint instanceId;
uniform vec3 cameraPos;
uniform vec3 sunDir;
uniform float ambient;
uniform float sun;
uniform float flash;
uniform float flashRange;
layout(location = 0) out vec4 fragColor;
layout(location = 1) out uint fragId;
void main() {
  vec3 n = normalize(cross(dFdx(worldPos), dFdy(worldPos)));
  vec3 toCam = cameraPos - worldPos;
  float d = max(length(toCam), 1e-4);
  vec3 v = toCam / d;
  if (dot(n, v) < 0.0) n = -n;
  float lit = ambient + sun * max(dot(n, -sunDir), 0.0);
  float fall = min(1.0, (flashRange * flashRange) / (d * d));
  lit += flash * max(dot(n, v), 0.0) * fall;
  fragColor = vec4(min(color.rgb * lit, vec3(1.0)), 1.0);
  fragId = instanceId;
}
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

struct GpuMesh {
  GLuint vao = 0, vbo = 0, ebo = 0;
  GLsizei count = 0;
  Vec3 centre = Vec3::Zero();  // bounding sphere, mesh frame (view-frustum culling)
  double radius = 0;
};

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
    const GLuint vs = compile(GL_VERTEX_SHADER, kVertexShader);
    const GLuint fs = compile(GL_FRAGMENT_SHADER, kFragmentShader);
    program_ = glCreateProgram();
    glAttachShader(program_, vs);
    glAttachShader(program_, fs);
    glLinkProgram(program_);
    GLint ok = 0;
    glGetProgramiv(program_, GL_LINK_STATUS, &ok);
    if (!ok) throw Error(ErrorCode::kInternal, "osmesa renderer", "program", "link failed");
    glDeleteShader(vs);
    glDeleteShader(fs);
    uModel_ = glGetUniformLocation(program_, "model");
    uViewProj_ = glGetUniformLocation(program_, "viewProj");
    uColor_ = glGetUniformLocation(program_, "color");
    uId_ = glGetUniformLocation(program_, "instanceId");
    uCamera_ = glGetUniformLocation(program_, "cameraPos");
    uSunDir_ = glGetUniformLocation(program_, "sunDir");
    uAmbient_ = glGetUniformLocation(program_, "ambient");
    uSun_ = glGetUniformLocation(program_, "sun");
    uFlash_ = glGetUniformLocation(program_, "flash");
    uFlashRange_ = glGetUniformLocation(program_, "flashRange");
  }

  ~OsmesaRenderer() override {
    makeCurrent();
    for (auto& m : meshes_) {
      glDeleteVertexArrays(1, &m.vao);
      glDeleteBuffers(1, &m.vbo);
      glDeleteBuffers(1, &m.ebo);
    }
    releaseTargets();
    if (program_) glDeleteProgram(program_);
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
    makeCurrent();
    GpuMesh g;
    glGenVertexArrays(1, &g.vao);
    glBindVertexArray(g.vao);
    glGenBuffers(1, &g.vbo);
    glBindBuffer(GL_ARRAY_BUFFER, g.vbo);
    glBufferData(GL_ARRAY_BUFFER, mesh.positions.size() * sizeof(float), mesh.positions.data(),
                 GL_STATIC_DRAW);
    glGenBuffers(1, &g.ebo);
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, g.ebo);
    glBufferData(GL_ELEMENT_ARRAY_BUFFER, mesh.indices.size() * sizeof(std::uint32_t),
                 mesh.indices.data(), GL_STATIC_DRAW);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 3 * sizeof(float), nullptr);
    glBindVertexArray(0);
    g.count = static_cast<GLsizei>(mesh.indices.size());
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
    for (std::size_t i = 0; i < nv; ++i) {
      const Eigen::Vector3f p(mesh.positions[3 * i], mesh.positions[3 * i + 1],
                              mesh.positions[3 * i + 2]);
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    g.centre = (0.5f * (lo + hi)).cast<double>();
    for (std::size_t i = 0; i < nv; ++i)
      g.radius = std::max(g.radius, (Vec3(mesh.positions[3 * i], mesh.positions[3 * i + 1],
                                          mesh.positions[3 * i + 2]) -
                                     g.centre)
                                        .norm());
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
  std::string description() const override { return description_; }

  void render(const View& view, Frame& frame, bool color, bool depth, bool ids) override {
    const CameraIntrinsics& K = view.intrinsics;
    if (K.width <= 0 || K.height <= 0 || K.fx <= 0 || K.fy <= 0 || view.nearClip <= 0 ||
        view.farClip <= view.nearClip)
      throw Error(ErrorCode::kInvalidArgument, "osmesa renderer", "view",
                  "needs positive size, focal lengths and 0 < near < far");
    makeCurrent();
    ensureTargets(K.width, K.height);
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
    glDisable(GL_CULL_FACE);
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

    glUseProgram(program_);
    glUniformMatrix4fv(uViewProj_, 1, GL_FALSE, vp);
    const Vec3 c = view.X_Map_Optical.translation();
    glUniform3f(uCamera_, static_cast<float>(c.x()), static_cast<float>(c.y()),
                static_cast<float>(c.z()));
    const Vec3 sd = view.lighting.sunDirection.normalized();
    glUniform3f(uSunDir_, static_cast<float>(sd.x()), static_cast<float>(sd.y()),
                static_cast<float>(sd.z()));
    glUniform1f(uAmbient_, static_cast<float>(view.lighting.ambient));
    glUniform1f(uSun_, static_cast<float>(view.lighting.sun));
    glUniform1f(uFlash_, static_cast<float>(view.lighting.flash));
    glUniform1f(uFlashRange_, static_cast<float>(view.lighting.flashRange));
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
    for (const auto& [z, i] : order_) {
      const Object& o = objects_[static_cast<std::size_t>(i)];
      const GpuMesh& m = meshes_[static_cast<std::size_t>(o.mesh)];
      glUniformMatrix4fv(uModel_, 1, GL_FALSE, o.model);
      glUniform4fv(uColor_, 1, o.rgba);
      glUniform1ui(uId_, o.id);
      glBindVertexArray(m.vao);
      glDrawElements(GL_TRIANGLES, m.count, GL_UNSIGNED_INT, nullptr);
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
      for (int r = 0; r < H; ++r) {  // glReadPixels rows are bottom-up
        const std::uint8_t* src = &scratch8_[static_cast<std::size_t>(H - 1 - r) * W * 4];
        std::uint8_t* dst = &frame.rgb[static_cast<std::size_t>(r) * W * 3];
        for (int x = 0; x < W; ++x) {
          dst[3 * x] = src[4 * x];
          dst[3 * x + 1] = src[4 * x + 1];
          dst[3 * x + 2] = src[4 * x + 2];
        }
      }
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
      for (int r = 0; r < H; ++r) {
        const float* src = &scratchF_[static_cast<std::size_t>(H - 1 - r) * W];
        float* dst = &frame.depth[static_cast<std::size_t>(r) * W];
        for (int x = 0; x < W; ++x) {
          const double d = src[x];
          // Window depth d in [0, 1] back to eye z: z = f n / (f - (f - n) d).
          dst[x] = d >= 1.0 ? 0.0f : static_cast<float>(f * n / (f - (f - n) * d));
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
  GLuint program_ = 0;
  GLint uModel_ = -1, uViewProj_ = -1, uColor_ = -1, uId_ = -1, uCamera_ = -1, uSunDir_ = -1,
        uAmbient_ = -1, uSun_ = -1, uFlash_ = -1, uFlashRange_ = -1;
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
