// Scene upload, per-frame poses, lighting from the world spec, depth noise.
#include "twin/camera.hpp"

#include <pthread.h>
#include <time.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <condition_variable>
#include <exception>
#include <functional>
#include <map>
#include <mutex>
#include <thread>
#include <tuple>
#include <utility>

#include "core/error.hpp"
#include "twin/internal.hpp"

namespace fiore::twin {
namespace {

// Standard normal CDF and its inverse by bisection (exact to ~1e-12; table build and the rare
// tail samples only).
double normalCdf(double x) {
  return 0.5 * std::erfc(-x / std::sqrt(2.0));
}
double normalQuantile(double u) {
  double lo = -40.0, hi = 40.0;
  for (int i = 0; i < 48; ++i) {
    const double mid = 0.5 * (lo + hi);
    (normalCdf(mid) < u ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// The depth noise generator: xoshiro256++ (one 64-bit draw per pixel: 24 bits decide the
// dropout, 40 bits give the Gaussian) and the Gaussian by inverting the normal CDF: linear
// interpolation in a 4096-cell table of quantiles, exact bisection in the two outermost cells
// (probability 1/2048). About 2 ns per pixel where Box-Muller on mt19937_64 took ~20 ns;
// its own seeded stream, so rendering never perturbs the physics noise.
class DepthNoise {
 public:
  static constexpr int kCells = 4096;

  explicit DepthNoise(std::uint64_t seed) {
    for (auto& w : s_) {  // splitmix64 seeding
      seed += 0x9E3779B97F4A7C15ull;
      std::uint64_t z = seed;
      z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
      z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
      w = z ^ (z >> 31);
    }
  }

  std::uint64_t next() {
    const std::uint64_t r = rotl(s_[0] + s_[3], 23) + s_[0];
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return r;
  }

  // Dropout test on the draw's top 24 bits: probability threshold / 2^24.
  static std::uint64_t dropoutThreshold(double p) {
    return static_cast<std::uint64_t>(std::clamp(p, 0.0, 1.0) * 16777216.0);
  }
  static bool dropped(std::uint64_t r, std::uint64_t threshold) { return (r >> 40) < threshold; }

  // Standard normal from the draw's low 40 bits.
  static double gaussian(std::uint64_t r) {
    const double u = (static_cast<double>(r & ((1ull << 40) - 1)) + 0.5) * 0x1p-40;  // (0, 1)
    const double x = u * kCells;
    const int k = static_cast<int>(x);
    if (k <= 0 || k >= kCells - 1) return normalQuantile(u);
    const auto& T = table();
    return T[k] + (x - k) * (T[k + 1] - T[k]);
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  static const std::array<double, kCells + 1>& table() {
    static const std::array<double, kCells + 1> t = [] {
      std::array<double, kCells + 1> q{};
      for (int k = 1; k < kCells; ++k)
        q[k] = normalQuantile(static_cast<double>(k) / kCells);
      return q;
    }();
    return t;
  }
  std::uint64_t s_[4];
};

// One thread that owns the OSMesa context: every GL call (context creation, render, the
// context's destruction) runs on it, one job at a time; post() returns at once, wait() blocks
// until the job is done and rethrows what it threw.
class RenderThread {
 public:
  RenderThread() : thread_([this] { loop(); }) {}
  ~RenderThread() {
    {
      std::lock_guard<std::mutex> l(m_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void post(std::function<void()> job) {
    wait();
    {
      std::lock_guard<std::mutex> l(m_);
      job_ = std::move(job);
      pending_ = true;
    }
    cv_.notify_all();
  }
  void wait() {
    std::unique_lock<std::mutex> l(m_);
    done_.wait(l, [&] { return !pending_; });
    if (error_) {
      std::exception_ptr e = error_;
      error_ = nullptr;
      std::rethrow_exception(e);
    }
  }
  void run(std::function<void()> job) {
    post(std::move(job));
    wait();
  }
  // CPU seconds this thread has used (0 where the clock is unavailable).
  double cpuSeconds() {
    clockid_t id;
    timespec ts{};
    if (pthread_getcpuclockid(thread_.native_handle(), &id) != 0 || clock_gettime(id, &ts) != 0)
      return 0.0;
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  }

 private:
  void loop() {
    for (;;) {
      std::function<void()> job;
      {
        std::unique_lock<std::mutex> l(m_);
        cv_.wait(l, [&] { return pending_ || stop_; });
        if (!pending_) return;
        job = std::move(job_);
      }
      std::exception_ptr error;
      try {
        job();
      } catch (...) {
        error = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> l(m_);
        error_ = error;
        pending_ = false;
      }
      done_.notify_all();
    }
  }
  std::mutex m_;
  std::condition_variable cv_, done_;
  std::function<void()> job_;
  bool pending_ = false, stop_ = false;
  std::exception_ptr error_;
  std::thread thread_;
};

}  // namespace

struct TwinCamera::Impl {
  Twin& twin;
  std::unique_ptr<render::Renderer> r;
  CameraOptions opt;
  DepthNoise noise;
  std::vector<int> objectOfVisual;  // renderer object per twin visual item
  std::vector<char> dynamic;        // pose changes with time
  std::vector<std::string> names{""};
  std::map<std::string, std::uint32_t> ids;
  render::Frame colorFrame, depthFrame;
  std::int64_t posedAt = -1;
  std::uint64_t revision = 0;  // twin.visualsRevision() uploaded
  std::vector<char> shown;     // visibility last set per visual item
  std::map<const TriangleMesh*, int> meshCache;
  std::map<std::tuple<int, double, double, double, double, double>, int> primCache;

  std::unique_ptr<RenderThread> thread;  // owns r's GL context (CameraOptions::renderThread)
  RgbdImage pending;                     // startCapture's image (metadata), until finished
  bool inFlight = false;

  Impl(Twin& t, std::unique_ptr<render::Renderer> rr, const CameraOptions& o)
      : twin(t), r(std::move(rr)), opt(o), noise(o.seed) {
    if (!r) {
      if (opt.renderThread) {
        thread = std::make_unique<RenderThread>();
        thread->run([this] { r = render::makeOsmesaRenderer(); });
      } else {
        r = render::makeOsmesaRenderer();
      }
    }
  }
  ~Impl() {
    if (!thread) return;
    try {
      thread->wait();
    } catch (...) {  // a failed frame nobody collected: the context goes anyway
    }
    try {
      thread->run([this] { r.reset(); });
    } catch (...) {
    }
  }

  // Renderer state (poses, meshes, frames, the noise stream) is touched only while the render
  // thread is idle.
  void idle() {
    if (thread) thread->wait();
  }
  // Runs a job with the GL context: on the render thread (blocking) or here.
  void withContext(const std::function<void()>& job) {
    if (thread)
      thread->run(job);
    else
      job();
  }

  // Uploads the visual items not uploaded yet and applies visibility changes (runtime
  // obstacles, split peduncles): the twin's item list only grows.
  void upload() {
    const auto& items = twin.visualItems();
    const int staticAnchor = static_cast<int>(twin.robot().model.links.size());
    for (std::size_t i = objectOfVisual.size(); i < items.size(); ++i) {
      const VisualItem& v = items[i];
      const Shape& s = v.geometry->shape;
      int mesh = -1;
      shown.push_back(1);
      if (s.type == ShapeType::kMesh) {
        if (!s.mesh) {
          objectOfVisual.push_back(-1);
          dynamic.push_back(0);
          continue;
        }
        auto it = meshCache.find(s.mesh.get());
        if (it == meshCache.end()) {
          render::MeshData md;
          for (const auto& p : s.mesh->vertices)
            for (int k = 0; k < 3; ++k)
              md.positions.push_back(static_cast<float>(p[k]));
          for (const auto& t : s.mesh->triangles)
            md.indices.insert(md.indices.end(), t.begin(), t.end());
          it = meshCache.emplace(s.mesh.get(), r->addMesh(md)).first;
        }
        mesh = it->second;
      } else {
        const auto key = std::make_tuple(static_cast<int>(s.type), s.size.x(), s.size.y(),
                                         s.size.z(), s.radius, s.length);
        auto it = primCache.find(key);
        if (it == primCache.end()) {
          auto tessellate = [&](int segments) {
            switch (s.type) {
              case ShapeType::kBox: return render::boxMesh(s.size);
              case ShapeType::kCylinder: return render::cylinderMesh(s.radius, s.length, segments);
              case ShapeType::kSphere: return render::sphereMesh(s.radius, segments);
              case ShapeType::kCapsule: return render::capsuleMesh(s.radius, s.length, segments);
              case ShapeType::kMesh: break;
            }
            return render::MeshData{};
          };
          const int exact = r->addMesh(tessellate(16));
          it = primCache.emplace(key, exact).first;
          if (s.type != ShapeType::kBox && opt.levelOfDetail) {
            // Round shapes far away: fewer segments around, where the chord's sag r (1 -
            // cos(pi / n)) stays under half a pixel: 8 below 6.6 px of projected radius, 4
            // below 1.7 px (stems, strings and peduncles down the aisle). Near ones stay exact.
            int finer = exact;
            for (const auto& [segments, pixels] : {std::pair{8, 6.6}, std::pair{4, 1.7}}) {
              const int coarse = r->addMesh(tessellate(segments));
              r->setLevelOfDetail(finer, coarse, s.radius, pixels);
              finer = coarse;
            }
          }
        }
        mesh = it->second;
      }
      auto id = ids.find(v.instance);
      if (id == ids.end()) {
        id = ids.emplace(v.instance, static_cast<std::uint32_t>(names.size())).first;
        names.push_back(v.instance);
      }
      const int obj = r->addObject(mesh, v.rgba, id->second);
      r->setPose(obj, twin.anchorPose(v.anchor) * v.X_Anchor_Geom);
      objectOfVisual.push_back(obj);
      dynamic.push_back(v.anchor != staticAnchor);
    }
    for (std::size_t i = 0; i < items.size(); ++i)
      if (objectOfVisual[i] >= 0 && shown[i] != static_cast<char>(items[i].visible)) {
        shown[i] = items[i].visible;
        r->setVisible(objectOfVisual[i], items[i].visible);
      }
    revision = twin.visualsRevision();
  }

  void updatePoses() {
    if (revision != twin.visualsRevision()) {
      upload();
      posedAt = -1;
    }
    if (posedAt == twin.stepCount()) return;
    const auto& items = twin.visualItems();
    for (std::size_t i = 0; i < items.size(); ++i)
      if (dynamic[i] && objectOfVisual[i] >= 0)
        r->setPose(objectOfVisual[i], twin.anchorPose(items[i].anchor) * items[i].X_Anchor_Geom);
    posedAt = twin.stepCount();
  }

  // Range gate, dropouts, sigma(z) = sigma0 + k z^2 Gaussian noise and quantisation.
  void applyNoise(render::Frame& f) {
    const auto& cam = twin.robot().camera;
    const auto& N = cam.depthNoise;
    const float zMin = static_cast<float>(cam.depthMinRange),
                zMax = static_cast<float>(cam.depthMaxRange);
    const std::uint64_t drop = DepthNoise::dropoutThreshold(N.dropout);
    const double q = N.quantizationStep, invQ = q > 0 ? 1.0 / q : 0.0;
    for (float& z : f.depth) {
      if (z <= 0) continue;
      if (z < zMin || z > zMax) {
        z = 0;
        continue;
      }
      if (!opt.depthNoise) continue;
      const std::uint64_t r = noise.next();
      if (DepthNoise::dropped(r, drop)) {
        z = 0;
        continue;
      }
      double v = z + N.sigmaAt(z) * DepthNoise::gaussian(r);
      if (v <= 0) {
        z = 0;
        continue;
      }
      // Nearest multiple of q (v > 0: truncation of v / q + 1/2 rounds).
      if (q > 0) v = q * static_cast<double>(static_cast<std::int64_t>(v * invQ + 0.5));
      z = static_cast<float>(v);
    }
  }
};

namespace {
CameraIntrinsics toIntrinsics(const robots::PinholeIntrinsics& p) {
  CameraIntrinsics k;
  k.width = p.width;
  k.height = p.height;
  k.fx = p.fx;
  k.fy = p.fy;
  k.cx = p.cx;
  k.cy = p.cy;
  return k;
}
}  // namespace

TwinCamera::TwinCamera(Twin& twin, std::unique_ptr<render::Renderer> renderer,
                       const CameraOptions& options)
    : impl_(std::make_unique<Impl>(twin, std::move(renderer), options)) {
  impl_->upload();
}
TwinCamera::~TwinCamera() = default;

CameraIntrinsics TwinCamera::colorIntrinsics() const {
  return toIntrinsics(impl_->twin.robot().camera.color);
}
CameraIntrinsics TwinCamera::depthIntrinsics() const {
  return toIntrinsics(impl_->twin.robot().camera.depth);
}

render::Lighting TwinCamera::lighting(bool* flashUsed) const {
  const auto& L = impl_->twin.lighting();
  const auto& cam = impl_->twin.robot().camera;
  render::Lighting l;
  switch (L.mode) {
    case worlds::LightingMode::kAmbient:  // daylight through the greenhouse film
      l.ambient = std::max(L.ambient, 0.3);
      l.sun = 0.6;
      break;
    case worlds::LightingMode::kFlash:  // overcast: weak daylight, the flash does the work
      l.ambient = L.ambient;
      l.sun = 0.25;
      break;
    case worlds::LightingMode::kDim:
      l.ambient = L.ambient * 0.5;
      l.sun = 0.05;
      break;
  }
  // Scene illuminance, a rough map of the light levels to lux for the flash threshold.
  const double lux = 1000.0 * (l.ambient + l.sun);
  const bool flash = cam.flashIntensity > 0 &&
                     (L.mode == worlds::LightingMode::kFlash || lux < cam.flashThresholdLux);
  if (flash) {
    l.flash = 0.7 * cam.flashIntensity * (L.mode == worlds::LightingMode::kFlash ? L.flash : 1.0);
    l.flashRange = 0.6;
  }
  if (flashUsed) *flashUsed = flash;
  return l;
}

void TwinCamera::renderView(const Pose& X_Map_Optical, const CameraIntrinsics& K, double nearClip,
                            double farClip, render::Frame& frame, bool color, bool depth, bool ids,
                            bool noisy) {
  auto& I = *impl_;
  I.idle();
  I.updatePoses();
  render::View v;
  v.X_Map_Optical = X_Map_Optical;
  v.intrinsics = K;
  v.nearClip = nearClip;
  v.farClip = farClip;
  v.lighting = lighting();
  I.withContext([&] { I.r->render(v, frame, color, depth, ids); });
  if (depth && noisy) I.applyNoise(frame);
}

RgbdImage TwinCamera::capture() {
  RgbdImage img;
  capture(img);
  return img;
}

void TwinCamera::capture(RgbdImage& img) {
  startCapture();
  finishCapture(img);
}

void TwinCamera::startCapture() {
  auto& I = *impl_;
  if (I.inFlight)
    throw Error(ErrorCode::kInvalidArgument, "twin camera", "startCapture",
                "the previous capture has not been collected with finishCapture()");
  I.idle();
  I.updatePoses();
  const auto& cam = I.twin.robot().camera;
  RgbdImage& img = I.pending;
  img.stamp = I.twin.time();
  img.colorFrame = cam.color.frame;
  img.depthFrame = cam.depth.frame;
  img.colorIntrinsics = colorIntrinsics();
  img.depthIntrinsics = depthIntrinsics();
  img.X_Map_ColorOptical = I.twin.X_Map_ColorOptical();
  img.X_Map_DepthOptical = I.twin.X_Map_DepthOptical();
  render::View vc, vd;
  vc.lighting = vd.lighting = lighting(&img.flashUsed);
  vc.X_Map_Optical = img.X_Map_ColorOptical;
  vc.intrinsics = img.colorIntrinsics;
  vc.nearClip = cam.colorNear;
  vc.farClip = cam.colorFar;
  // Depth: clip a little beyond the valid range, then the range gate inside the noise model.
  vd.X_Map_Optical = img.X_Map_DepthOptical;
  vd.intrinsics = img.depthIntrinsics;
  vd.nearClip = 0.05;
  vd.farClip = cam.depthMaxRange + 1.0;
  // The depth noise of a capture depends on the seed and the twin's step only, not on how many
  // frames came before: a mission that takes one capture more or less (a retry, a timing
  // difference) still sees the same noise in every later frame.
  I.noise = DepthNoise(
      I.opt.seed ^ (0xD1B54A32D192ED03ull * static_cast<std::uint64_t>(I.twin.stepCount() + 1)));
  // The job reads only the renderer's copy of the scene (poses set above), its own frames and
  // the noise stream: the twin may step on meanwhile.
  auto job = [&I, vc, vd] {
    I.r->render(vc, I.colorFrame, true, false, I.opt.instanceIds);
    if (!I.opt.instanceIds) I.colorFrame.ids.clear();
    I.r->render(vd, I.depthFrame, false, true, false);
    I.applyNoise(I.depthFrame);
  };
  I.inFlight = true;
  if (I.thread)
    I.thread->post(job);
  else
    job();
}

void TwinCamera::finishCapture(RgbdImage& img) {
  auto& I = *impl_;
  if (!I.inFlight)
    throw Error(ErrorCode::kInvalidArgument, "twin camera", "finishCapture",
                "no capture in flight: call startCapture() first");
  I.inFlight = false;
  I.idle();  // rethrows the render thread's error, if any
  const RgbdImage& p = I.pending;
  img.stamp = p.stamp;
  img.colorFrame = p.colorFrame;
  img.depthFrame = p.depthFrame;
  img.colorIntrinsics = p.colorIntrinsics;
  img.depthIntrinsics = p.depthIntrinsics;
  img.X_Map_ColorOptical = p.X_Map_ColorOptical;
  img.X_Map_DepthOptical = p.X_Map_DepthOptical;
  img.flashUsed = p.flashUsed;
  // Hand the buffers over instead of copying them: the frames get the image's old ones, which
  // the next capture refills (allocation-free when the caller keeps its image).
  std::swap(img.color, I.colorFrame.rgb);
  std::swap(img.depth, I.depthFrame.depth);
}

bool TwinCamera::captureInFlight() const {
  return impl_->inFlight;
}

double TwinCamera::renderThreadCpuSeconds() const {
  return impl_->thread ? impl_->thread->cpuSeconds() : 0.0;
}

const std::vector<std::uint32_t>& TwinCamera::lastInstanceIds() const {
  impl_->idle();
  return impl_->colorFrame.ids;
}
const std::vector<std::string>& TwinCamera::instanceNames() const {
  return impl_->names;
}
std::uint32_t TwinCamera::instanceId(const std::string& name) const {
  auto it = impl_->ids.find(name);
  return it == impl_->ids.end() ? 0 : it->second;
}
const render::Renderer& TwinCamera::renderer() const {
  return *impl_->r;
}

}  // namespace fiore::twin
