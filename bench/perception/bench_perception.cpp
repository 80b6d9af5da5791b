// fiore_bench_perception: milliseconds per frame of the far-view (detect + localize) and
// close-view (detect + localize + peduncle) pipelines at 640x480 and 1280x720, thesis vs fiore
// configuration on the same rendered frames in the same run; median and p95.
// Goal (issue): fiore < 15 ms per 640x480 frame.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "perception/localization.hpp"
#include "perception/peduncle.hpp"
#include "perception/pipeline.hpp"
#include "perception/refine.hpp"
#include "robots/robot_description.hpp"
#include "twin/camera.hpp"
#include "twin/twin.hpp"
#include "worlds/spec.hpp"
#include "worlds/world.hpp"

namespace {

using namespace fiore;
using Clock = std::chrono::steady_clock;

Pose lookAt(const Vec3& eye, const Vec3& target) {
  const Vec3 z = (target - eye).normalized();
  const Vec3 x = Vec3(0, 0, -1).cross(z).normalized();
  Pose X = Pose::Identity();
  X.linear().col(0) = x;
  X.linear().col(1) = z.cross(x);
  X.linear().col(2) = z;
  X.translation() = eye;
  return X;
}

struct Frames {
  std::vector<perception::RgbdFrame> far, close;
};

// Renders `n` far (0.9 m) and close (0.35 m) views of ripe flowers at the given colour size.
Frames render(twin::TwinCamera& cam, const robots::RobotDescription& robot,
              const worlds::LoadedWorld& world, int w, int h, int n) {
  CameraIntrinsics kc = cam.colorIntrinsics();
  const double s = static_cast<double>(w) / kc.width;
  kc = {w, h, kc.fx * s, kc.fy * s, w / 2.0, h / 2.0};
  const CameraIntrinsics kd = cam.depthIntrinsics();
  const Pose X_ColorDepth = robot.X_Tool0_CameraColor.inverse() * robot.X_Tool0_CameraDepth;
  Frames out;
  std::vector<const worlds::FlowerTruth*> ripe;
  for (const auto& f : world.data.truth.flowers)
    if (f.ripe) ripe.push_back(&f);
  twin::render::Frame cf, df;
  for (int i = 0; i < 2 * n; ++i) {
    const worlds::FlowerTruth& f = *ripe[static_cast<std::size_t>(i / 2) % ripe.size()];
    const bool close = i % 2 == 1;
    const double side = f.aisle > f.bed ? 1.0 : -1.0;
    const double az = 0.5 * std::sin(1.7 * i);
    const Vec3 dir(std::sin(az), side * std::cos(az), 0.25);
    const Pose X = lookAt(f.center + (close ? 0.35 : 0.9) * dir.normalized(), f.center);
    cam.renderView(X, kc, 0.05, 10.0, cf, true, false, false, false);
    cam.renderView(X * X_ColorDepth, kd, 0.05, 5.0, df, false, true, false, true);
    perception::RgbdFrame fr;
    cv::cvtColor(cv::Mat(h, w, CV_8UC3, cf.rgb.data()), fr.color, cv::COLOR_RGB2BGR);
    fr.color_intrinsics = {w, h, kc.fx, kc.fy, kc.cx - 0.5, kc.cy - 0.5};
    fr.depth = cv::Mat(kd.height, kd.width, CV_32F, df.depth.data()).clone();
    fr.depth_intrinsics = {kd.width, kd.height, kd.fx, kd.fy, kd.cx - 0.5, kd.cy - 0.5};
    fr.X_ColorDepth = X_ColorDepth;
    (close ? out.close : out.far).push_back(std::move(fr));
  }
  return out;
}

// CPU time of the process (ms, all threads: OpenCV parallelizes some calls): the machine is
// shared, so wall time is inflated by load; CPU time is not.
double cpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

struct Figures {
  double median = 0, p95 = 0;                            // wall ms
  double cpuMedian = 0, cpuP95 = 0;                      // thread CPU ms
  double detectCpu = 0, refineCpu = 0, peduncleCpu = 0;  // mean CPU ms per frame by stage
  // Inside refine+localize (fiore, measured on a separate pass over the same detections): the
  // depth-to-colour map, splitByDepth over the detections, localizeAll of the pieces.
  double mapCpu = 0, splitCpu = 0, localizeCpu = 0;
  int detections = 0;
};

Figures time(const std::vector<perception::RgbdFrame>& frames, const perception::PipelineConfig& c,
             bool close, bool fiorePath, int repeats) {
  perception::FlowerDetector det(c);
  const perception::PeduncleParams pp;
  const perception::RefineParams rp;
  std::vector<double> ms, cpu;
  // Per frame (FIORE_BENCH_FRAMES=1): CPU ms of every repeat by stage, to find slow frames.
  const std::size_t nf = frames.size();
  std::vector<std::vector<double>> frameDetect(nf), frameRefine(nf), framePed(nf);
  std::vector<int> frameDets(nf, 0);
  Figures fig;
  for (int r = 0; r < repeats; ++r)
    for (std::size_t fi = 0; fi < nf; ++fi) {
      const auto& f = frames[fi];
      const auto t0 = Clock::now();
      const double c0 = cpuMs();
      auto res = det.detect(f.color, close ? perception::View::kClose : perception::View::kFar);
      double c1 = cpuMs();
      double c2 = c1;
      double excluded = 0;  // CPU ms of the stage-by-stage pass, not part of the pipeline
      int n = 0;
      if (fiorePath && r == 0) {
        // Stage by stage, outside the timed pipeline: map, depth split, localization.
        const double s0 = cpuMs();
        const cv::Mat map = perception::depthToColorMap(f);
        const double s1 = cpuMs();
        std::vector<perception::Detection> pieces;
        for (const auto& d : res.detections)
          for (auto& p : perception::splitByDepth(d, f, map, rp.depth_split, close).pieces)
            pieces.push_back(std::move(p));
        const double s2 = cpuMs();
        perception::localizeAll(pieces, f, c.localization, &map);
        const double s3 = cpuMs();
        fig.mapCpu += s1 - s0;
        fig.splitCpu += s2 - s1;
        fig.localizeCpu += s3 - s2;
        excluded = cpuMs() - s0;
        c1 += excluded;
      }
      if (fiorePath) {
        // One depth-to-colour map per frame, shared by the refinement and the peduncles.
        const cv::Mat map = perception::depthToColorMap(f);
        auto located = perception::refineDetections(std::move(res.detections), f, c.localization,
                                                    rp, close, map);
        c2 = cpuMs();
        if (close) {
          const perception::DepthRoiIndex index(map);  // shared by the frame's peduncles
          for (const auto& ld : located)
            if (ld.detection.ripe && ld.location && ld.location->p_Camera_Flower.z() < 0.8)
              n += perception::findPeduncle(ld.detection, f, pp, &map, &index).found();
        }
        n += static_cast<int>(located.size());
      } else {
        n = static_cast<int>(perception::localizeAll(res.detections, f, c.localization).size());
        c2 = cpuMs();
      }
      const double c3 = cpuMs();
      ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count() - excluded);
      cpu.push_back(c3 - c0 - excluded);
      fig.detectCpu += c1 - excluded - c0;
      fig.refineCpu += c2 - c1;
      fig.peduncleCpu += c3 - c2;
      frameDetect[fi].push_back(c1 - excluded - c0);
      frameRefine[fi].push_back(c2 - c1);
      framePed[fi].push_back(c3 - c2);
      if (r == 0) fig.detections += n;
      if (r == 0) frameDets[fi] = n;
    }
  if (const char* pf = std::getenv("FIORE_BENCH_FRAMES"); pf && fiorePath) {
    auto med = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v[v.size() / 2];
    };
    for (std::size_t fi = 0; fi < nf; ++fi)
      std::printf(
          "  frame %zu %dx%d %s: CPU ms median detect %.2f refine %.2f peduncle %.2f "
          "(max total %.2f) dets+peds %d\n",
          fi, frames[fi].color.cols, frames[fi].color.rows, close ? "close" : "far",
          med(frameDetect[fi]), med(frameRefine[fi]), med(framePed[fi]),
          [&] {
            double m = 0;
            for (std::size_t k = 0; k < frameDetect[fi].size(); ++k)
              m = std::max(m, frameDetect[fi][k] + frameRefine[fi][k] + framePed[fi][k]);
            return m;
          }(),
          frameDets[fi]);
  }
  const double frames_ = static_cast<double>(ms.size());
  fig.detectCpu /= frames_;
  fig.refineCpu /= frames_;
  fig.peduncleCpu /= frames_;
  fig.mapCpu /= static_cast<double>(frames.size());
  fig.splitCpu /= static_cast<double>(frames.size());
  fig.localizeCpu /= static_cast<double>(frames.size());
  auto p95 = [](const std::vector<double>& v) {
    return v[std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(0.95 * v.size())) - 1)];
  };
  std::sort(ms.begin(), ms.end());
  std::sort(cpu.begin(), cpu.end());
  fig.median = ms[ms.size() / 2];
  fig.p95 = p95(ms);
  fig.cpuMedian = cpu[cpu.size() / 2];
  fig.cpuP95 = p95(cpu);
  return fig;
}

}  // namespace

int main(int argc, char** argv) {
  const int n = argc > 1 ? std::max(1, std::atoi(argv[1])) : 8;
  const robots::RobotDescription robot = robots::loadRobotDescription();
  worlds::GreenhouseSpec spec = worlds::defaultSpec();
  spec.beds.count = 2;
  spec.beds.plantsPerBed = 5;
  const std::string dir =
      (std::filesystem::temp_directory_path() / "fiore_bench_perception_world").string();
  worlds::writeWorld(worlds::generateWorld(spec), dir);
  const worlds::LoadedWorld world = worlds::loadWorld(dir);
  twin::Twin tw(robot, world);
  twin::CameraOptions co;
  co.instanceIds = false;
  twin::TwinCamera cam(tw, nullptr, co);

  std::printf("fiore_bench_perception: %d far + %d close rendered views per size (%s)\n", n, n,
              cam.renderer().description().c_str());
  std::printf("%-10s %-6s %-7s %10s %8s %10s %8s %6s %7s  %s\n", "size", "view", "config",
              "wall med", "p95", "CPU med", "p95", "dets", "ratio",
              "CPU ms by stage: detect / refine+localize (map, depth split, localize) / peduncle");
  for (const auto& [w, h] : {std::pair{640, 480}, std::pair{1280, 720}}) {
    const Frames fr = render(cam, robot, world, w, h, n);
    for (int close = 0; close < 2; ++close) {
      const auto& frames = close ? fr.close : fr.far;
      const Figures th = time(frames, perception::PipelineConfig::thesis(), close, false, 1);
      const Figures fi = time(frames, perception::PipelineConfig::fiore(), close, true, 5);
      char size[16];
      std::snprintf(size, sizeof size, "%dx%d", w, h);
      auto row = [&](const char* name, const Figures& x, const char* ratio) {
        std::printf(
            "%-10s %-6s %-7s %10.2f %8.2f %10.2f %8.2f %6d %7s  %.2f / %.2f (%.2f, %.2f, %.2f) / "
            "%.2f\n",
            size, close ? "close" : "far", name, x.median, x.p95, x.cpuMedian, x.cpuP95,
            x.detections, ratio, x.detectCpu, x.refineCpu, x.mapCpu, x.splitCpu, x.localizeCpu,
            x.peduncleCpu);
      };
      row("thesis", th, "1.0x");
      char ratio[16];
      std::snprintf(ratio, sizeof ratio, "%.1fx", th.cpuMedian / std::max(fi.cpuMedian, 1e-9));
      row("fiore", fi, ratio);
    }
  }
  std::printf(
      "goal: fiore < 15 ms per 640x480 frame (ms: wall and process CPU time; ratio: thesis CPU "
      "median / fiore CPU median)\n");
  return 0;
}
