#pragma once
// The server's mission control (server/mission_control.hpp) for `fiore serve`: each mission runs
// `fiore run`'s machinery (apps/run_commands.hpp, the twin backend) on its own background thread
// with its own output directory (journal.sqlite, report.json, report.txt, run.png). One mission
// at a time; cancel() stops it at its next step boundary (coordinator MissionHooks), and it
// still drives back to the dock and a safe state. The destructor cancels and joins.
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "server/mission_control.hpp"

namespace fiore::apps {

struct MissionServiceOptions {
  std::string baseDir = "out/missions";  // missions without out_dir: <baseDir>/<id>-<time>
  bool overlays = false;                 // close-view overlay PNGs (slow; off for the server)
};

class MissionService final : public server::MissionControl {
 public:
  explicit MissionService(MissionServiceOptions options = {});
  ~MissionService() override;
  MissionService(const MissionService&) = delete;
  MissionService& operator=(const MissionService&) = delete;

  std::string start(const server::MissionStartRequest& request) override;
  std::optional<server::MissionStatus> status(const std::string& id) const override;
  std::optional<server::MissionStatus> cancel(const std::string& id) override;

  struct Job;

 private:
  std::shared_ptr<Job> find(const std::string& id) const;  // needs mutex_
  MissionServiceOptions options_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Job>> jobs_;
  std::string latest_;
  int counter_ = 0;
};

}  // namespace fiore::apps
