#include "apps/mission_service.hpp"

#include <atomic>
#include <chrono>
#include <ctime>
#include <exception>
#include <filesystem>
#include <fstream>
#include <thread>

#include "apps/run_commands.hpp"
#include "coordinator/mission/faults.hpp"
#include "coordinator/mission/mission.hpp"
#include "core/error.hpp"
#include "worlds/spec.hpp"

namespace fiore::apps {

namespace fs = std::filesystem;

struct MissionService::Job {
  mutable std::mutex mutex;
  server::MissionStatus status;  // guarded by mutex
  std::atomic<bool> cancel{false};
  std::thread thread;

  server::MissionStatus snapshot() const {
    std::lock_guard lock(mutex);
    server::MissionStatus s = status;
    s.cancelRequested = cancel.load();
    if (!s.finished && s.cancelRequested) s.state = "cancelling";
    return s;
  }
};

MissionService::MissionService(MissionServiceOptions options) : options_(std::move(options)) {}

MissionService::~MissionService() {
  std::map<std::string, std::shared_ptr<Job>> jobs;
  {
    std::lock_guard lock(mutex_);
    jobs.swap(jobs_);
  }
  for (auto& [id, job] : jobs)
    job->cancel = true;
  for (auto& [id, job] : jobs)
    if (job->thread.joinable()) job->thread.join();
}

std::shared_ptr<MissionService::Job> MissionService::find(const std::string& id) const {
  const auto it = jobs_.find(id.empty() ? latest_ : id);
  return it == jobs_.end() ? nullptr : it->second;
}

std::string MissionService::start(const server::MissionStartRequest& r) {
  // ---- validate everything a client can get wrong before anything runs
  if (r.maxPlants < 0)
    throw Error(ErrorCode::kInvalidArgument, "mission.start", "max_plants", "must be >= 0");
  if (!r.worldDir.empty() && !r.specJson.empty())
    throw Error(ErrorCode::kInvalidArgument, "mission.start", "dir", "give dir or spec, not both");
  for (std::size_t i = 0; i < r.faults.size(); ++i) {
    coordinator::FaultPlan plan;
    try {
      coordinator::addFault(plan, r.faults[i], "mission.start");
    } catch (const Error& e) {
      throw Error(ErrorCode::kInvalidArgument, "mission.start", "faults[" + std::to_string(i) + "]",
                  e.element() + ": " + e.reason());
    }
  }
  if (!r.worldDir.empty() && !fs::is_directory(r.worldDir))
    throw Error(ErrorCode::kFileNotFound, "mission.start", "dir",
                "not a directory: '" + r.worldDir + "' (generate one with `fiore world generate`)");
  if (!r.specJson.empty()) {
    try {
      (void)worlds::parseSpecText(r.specJson, "mission.start");
    } catch (const Error& e) {
      throw Error(e.code(), "mission.start", e.element().empty() ? "spec" : "spec." + e.element(),
                  e.reason());
    }
  }

  std::lock_guard lock(mutex_);
  if (const auto last = find(""); last && !last->snapshot().finished)
    throw server::MissionBusy("mission '" + latest_ +
                                  "' is still running: one mission at a time (cancel it or "
                                  "wait for it to finish)",
                              latest_);
  if (const auto last = find(""); last && last->thread.joinable()) last->thread.join();

  const std::string id = "m" + std::to_string(++counter_);
  std::string outDir = r.outDir;
  if (outDir.empty()) {
    char stamp[32];
    const std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
    outDir = (fs::path(options_.baseDir) / (std::string(stamp) + "-" + id)).string();
  }
  std::error_code ec;
  fs::create_directories(outDir, ec);
  if (ec || !fs::is_directory(outDir))
    throw Error(ErrorCode::kInvalidArgument, "mission.start", "out_dir",
                "cannot create '" + outDir + "': " + (ec ? ec.message() : "not a directory"));
  outDir = fs::absolute(outDir).string();

  RunOptions ro;
  ro.worldDir = r.worldDir;
  if (!r.specJson.empty()) {
    ro.specPath = (fs::path(outDir) / "spec.json").string();
    std::ofstream f(ro.specPath, std::ios::binary);
    f << r.specJson;
    if (!f)
      throw Error(ErrorCode::kInvalidArgument, "mission.start", "out_dir",
                  "cannot write " + ro.specPath);
  }
  ro.seed = r.seed;
  ro.outDir = outDir;
  ro.faults = r.faults;
  ro.maxPlants = r.maxPlants;
  ro.progress = false;
  ro.printSummary = false;
  ro.overlays = options_.overlays;

  auto job = std::make_shared<Job>();
  job->status.id = id;
  job->status.state = "preparing";
  job->status.outDir = outDir;
  Job* j = job.get();
  ro.onProgress = [j](const coordinator::MissionProgress& p) {
    std::lock_guard l(j->mutex);
    auto& s = j->status;
    s.state = "running";
    s.phase = p.state;
    s.plantsDone = p.plantsDone;
    s.plantsTotal = p.plantsTotal;
    s.stopsDone = p.stopsDone;
    s.stopsTotal = p.stopsTotal;
    s.harvested = p.harvested;
    s.attempted = p.attempted;
    s.failed = p.failed;
    s.simTime = p.simTime;
    s.wallTime = p.wallTime;
    s.battery = p.battery;
  };
  ro.cancelRequested = [j] { return j->cancel.load(); };
  jobs_[id] = job;
  latest_ = id;
  job->thread = std::thread([j, ro = std::move(ro)] {
    try {
      const RunOutcome out = executeMission(ro);
      std::lock_guard l(j->mutex);
      auto& s = j->status;
      s.state = out.cancelled ? "cancelled" : "finished";
      s.resultStatus = out.status;
      s.atDock = out.atDock;
      s.stopsVisited = out.stopsVisited;
      s.stopsSkipped = out.stopsSkipped;
      s.harvested = out.harvestedBelieved;
      s.attempted = out.attempted;
      s.simTime = out.simSeconds;
      s.wallTime = out.wallSeconds;
      s.reportJsonPath = out.reportJsonPath;
      s.reportTextPath = out.reportTextPath;
      s.finished = true;
    } catch (const std::exception& e) {
      std::lock_guard l(j->mutex);
      j->status.state = "failed";
      j->status.error = e.what();
      j->status.finished = true;
    }
  });
  return id;
}

std::optional<server::MissionStatus> MissionService::status(const std::string& id) const {
  std::lock_guard lock(mutex_);
  const auto job = find(id);
  if (!job) return std::nullopt;
  return job->snapshot();
}

std::optional<server::MissionStatus> MissionService::cancel(const std::string& id) {
  std::lock_guard lock(mutex_);
  const auto job = find(id);
  if (!job) return std::nullopt;
  if (!job->snapshot().finished) job->cancel = true;
  return job->snapshot();
}

}  // namespace fiore::apps
