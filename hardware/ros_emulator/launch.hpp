#pragma once
// Child processes for tests and benches: a private rosmaster on a free loopback port and other
// commands (the emulator), each killed (process group) when its handle goes out of scope.

#include <sys/types.h>
#include <string>
#include <vector>

namespace fiore::hardware {

class ChildProcess {
 public:
  ChildProcess() = default;
  // Starts argv[0] (looked up in PATH) with `env` entries ("NAME=value") added; stdout and
  // stderr go to logPath ("" = inherited). Throws fiore::Error(kInternal) when spawn fails.
  ChildProcess(const std::vector<std::string>& argv, const std::vector<std::string>& env,
               const std::string& logPath);
  ~ChildProcess();
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&& other) noexcept;
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // False once the child exited (its wait status is then exitStatus()).
  bool running();
  int exitStatus() const { return status_; }  // raw wait status, -1 while unknown
  // SIGTERM (then SIGKILL after `grace` s) to the child's process group; returns the status.
  int stop(double grace = 2.0);
  void kill9();  // SIGKILL, no grace: a crashed driver
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int status_ = -1;
};

// A free TCP port on 127.0.0.1 (bound and released; race-tolerant for tests).
int freeLoopbackPort();

// rosmaster --core on 127.0.0.1:<port>; waits until it answers (throws kUnsupported after
// `timeout` s). uri() is its ROS_MASTER_URI.
class RosMaster {
 public:
  explicit RosMaster(const std::string& logPath = "", double timeout = 10.0, int port = 0);
  const std::string& uri() const { return uri_; }
  int port() const { return port_; }
  ChildProcess& process() { return proc_; }

 private:
  int port_ = 0;
  std::string uri_;
  ChildProcess proc_;
};

// True when an XML-RPC getPid call to the master at `uri` succeeds within `timeout` s.
bool masterAlive(const std::string& uri, double timeout);

}  // namespace fiore::hardware
