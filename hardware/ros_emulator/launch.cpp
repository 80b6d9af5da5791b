#include "hardware/ros_emulator/launch.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <string>
#include <thread>

#include "core/error.hpp"

extern char** environ;

namespace fiore::hardware {

ChildProcess::ChildProcess(const std::vector<std::string>& argv,
                           const std::vector<std::string>& env, const std::string& logPath) {
  if (argv.empty()) throw Error(ErrorCode::kInvalidArgument, "launch", "argv", "empty command");
  std::vector<std::string> envs;
  for (char** e = environ; *e; ++e) {
    std::string s(*e);
    bool overridden = false;
    for (const auto& x : env)
      if (s.substr(0, s.find('=') + 1) == x.substr(0, x.find('=') + 1)) overridden = true;
    if (!overridden) envs.push_back(s);
  }
  envs.insert(envs.end(), env.begin(), env.end());
  std::vector<char*> av, ev;
  for (const auto& a : argv)
    av.push_back(const_cast<char*>(a.c_str()));
  av.push_back(nullptr);
  for (const auto& e : envs)
    ev.push_back(const_cast<char*>(e.c_str()));
  ev.push_back(nullptr);

  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (!logPath.empty()) {
    posix_spawn_file_actions_addopen(&fa, 1, logPath.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
  }
  posix_spawnattr_t at;
  posix_spawnattr_init(&at);
  posix_spawnattr_setflags(&at, POSIX_SPAWN_SETPGROUP);
  posix_spawnattr_setpgroup(&at, 0);
  const int rc = posix_spawnp(&pid_, av[0], &fa, &at, av.data(), ev.data());
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&at);
  if (rc != 0) {
    pid_ = -1;
    throw Error(ErrorCode::kInternal, "launch", argv[0],
                std::string("spawn failed: ") + std::strerror(rc));
  }
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0) stop(2.0);
}

ChildProcess::ChildProcess(ChildProcess&& o) noexcept : pid_(o.pid_), status_(o.status_) {
  o.pid_ = -1;
}

ChildProcess& ChildProcess::operator=(ChildProcess&& o) noexcept {
  if (this != &o) {
    if (pid_ > 0) stop(2.0);
    pid_ = o.pid_;
    status_ = o.status_;
    o.pid_ = -1;
  }
  return *this;
}

bool ChildProcess::running() {
  if (pid_ <= 0) return false;
  int st = 0;
  const pid_t r = waitpid(pid_, &st, WNOHANG);
  if (r == pid_) {
    pid_ = -1;
    status_ = st;
    return false;
  }
  return true;
}

int ChildProcess::stop(double grace) {
  if (pid_ <= 0) return 0;
  ::kill(-pid_, SIGTERM);
  int st = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(grace);
  while (std::chrono::steady_clock::now() < deadline) {
    if (waitpid(pid_, &st, WNOHANG) == pid_) {
      pid_ = -1;
      return st;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(-pid_, SIGKILL);
  waitpid(pid_, &st, 0);
  pid_ = -1;
  return st;
}

void ChildProcess::kill9() {
  if (pid_ <= 0) return;
  ::kill(-pid_, SIGKILL);
  int st = 0;
  waitpid(pid_, &st, 0);
  pid_ = -1;
}

int freeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw Error(ErrorCode::kInternal, "launch", "socket", std::strerror(errno));
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof a;
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    const std::string why = std::strerror(errno);
    close(fd);
    throw Error(ErrorCode::kInternal, "launch", "bind 127.0.0.1:0", why);
  }
  close(fd);
  return ntohs(a.sin_port);
}

namespace {
bool portAnswers(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return false;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  const bool ok = connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  close(fd);
  return ok;
}
int portOf(const std::string& uri) {
  const auto c = uri.rfind(':');
  if (c == std::string::npos) return -1;
  try {
    return std::stoi(uri.substr(c + 1));
  } catch (...) {
    return -1;
  }
}
}  // namespace

bool masterAlive(const std::string& uri, double timeout) {
  const int port = portOf(uri);
  if (port <= 0) return false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout);
  do {
    if (portAnswers(port)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  } while (std::chrono::steady_clock::now() < deadline);
  return false;
}

RosMaster::RosMaster(const std::string& logPath, double timeout, int port) {
  port_ = port > 0 ? port : freeLoopbackPort();
  uri_ = "http://127.0.0.1:" + std::to_string(port_);
  // rosmaster is Debian's python3-rosmaster; the system interpreter has its modules.
  proc_ = ChildProcess(
      {"/usr/bin/python3", "/usr/bin/rosmaster", "--core", "-p", std::to_string(port_), "-w", "2"},
      {"ROS_MASTER_URI=" + uri_, "ROS_IP=127.0.0.1", "ROS_HOSTNAME=127.0.0.1", "PYTHONPATH=",
       "ROS_HOME=" +
           (logPath.empty() ? std::string("/tmp") : logPath.substr(0, logPath.rfind('/') + 1))},
      logPath);
  if (!masterAlive(uri_, timeout))
    throw Error(ErrorCode::kUnsupported, "launch", "rosmaster on " + uri_,
                "did not answer within " + std::to_string(timeout) + " s (log: " + logPath + ")");
}

}  // namespace fiore::hardware
