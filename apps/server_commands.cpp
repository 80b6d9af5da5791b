#include "apps/server_commands.hpp"

#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>

#include "apps/exit_codes.hpp"
#include "apps/mission_service.hpp"
#include "core/error.hpp"
#include "server/server.hpp"

namespace fiore::apps {

int serve(const ServeOptions& o) {
  server::ServiceOptions so;
  so.loadDefaultWorld = o.defaultWorld;
  MissionServiceOptions mso;
  mso.baseDir = o.missionsDir;
  so.missions = std::make_shared<MissionService>(mso);
  server::Service service(so);
  server::ServerOptions opt;
  opt.unixSocket = !o.noUnix;
  opt.socketPath = o.socketPath;
  opt.tcpPort = o.tcpPort;
  opt.token = o.token;
  opt.workers = o.workers;
  opt.maxMessageBytes = o.maxMessageBytes;
  opt.maxConnections = o.maxConnections;
  opt.maxQueued = o.maxQueued;
  opt.maxQueuedPerConnection = o.maxQueuedPerConnection;
  opt.requestTimeout = o.requestTimeout;
  opt.handleSignals = true;
  server::Server srv(service, opt);
  srv.start();
  // One line on stdout when ready: scripts wait for it.
  std::printf("fiore serve: listening%s%s%s workers=%d\n",
              srv.socketPath().empty() ? "" : " unix=", srv.socketPath().c_str(),
              srv.tcpPort() >= 0 ? (" tcp=127.0.0.1:" + std::to_string(srv.tcpPort())).c_str() : "",
              srv.options().workers);
  std::fflush(stdout);
  srv.wait();
  std::printf("fiore serve: stopped\n");
  return kExitOk;
}

namespace {

int connectTo(const CallOptions& o) {
  if (o.tcpPort >= 0) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<unsigned short>(o.tcpPort));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      ::close(fd);
      return -1;
    }
    return fd;
  }
  const std::string path = o.socketPath.empty() ? server::defaultSocketPath() : o.socketPath;
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, path.c_str(), sizeof(a.sun_path) - 1);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

}  // namespace

int call(const CallOptions& o) {
  using nlohmann::json;
  json params;
  try {
    params = json::parse(o.params);
  } catch (const json::exception& e) {
    std::fprintf(stderr, "fiore call: params are not valid JSON: %s\n", e.what());
    return kExitUsage;
  }
  if (!params.is_object()) {
    std::fprintf(stderr, "fiore call: params must be a JSON object\n");
    return kExitUsage;
  }
  if (o.tcpPort >= 0) params["token"] = o.token;
  const std::string line =
      json{{"jsonrpc", "2.0"}, {"id", 1}, {"method", o.method}, {"params", params}}.dump() + "\n";
  const int fd = connectTo(o);
  if (fd < 0) {
    std::fprintf(stderr, "fiore call: cannot connect to %s: %s\n",
                 o.tcpPort >= 0
                     ? ("127.0.0.1:" + std::to_string(o.tcpPort)).c_str()
                     : (o.socketPath.empty() ? server::defaultSocketPath() : o.socketPath).c_str(),
                 std::strerror(errno));
    return kExitFailure;
  }
  std::size_t off = 0;
  while (off < line.size()) {
    const ssize_t n = ::send(fd, line.data() + off, line.size() - off, MSG_NOSIGNAL);
    if (n <= 0) {
      ::close(fd);
      std::fprintf(stderr, "fiore call: send failed: %s\n", std::strerror(errno));
      return kExitFailure;
    }
    off += static_cast<std::size_t>(n);
  }
  std::string reply;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.timeout);
  char buf[65536];
  while (reply.find('\n') == std::string::npos) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        end - std::chrono::steady_clock::now());
    pollfd p{fd, POLLIN, 0};
    if (left.count() <= 0 || ::poll(&p, 1, static_cast<int>(left.count())) <= 0) {
      ::close(fd);
      std::fprintf(stderr, "fiore call: no answer within %.0f s\n", o.timeout);
      return kExitFailure;
    }
    const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    reply.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  json r;
  try {
    r = json::parse(reply.substr(0, reply.find('\n')));
  } catch (const json::exception&) {
    std::fprintf(stderr, "fiore call: malformed answer from the server\n");
    return kExitFailure;
  }
  if (r.contains("result")) {
    std::printf("%s\n", r["result"].dump(2).c_str());
    return kExitOk;
  }
  const json& e = r.value("error", json::object());
  const int code = e.value("code", 0);
  std::fprintf(stderr, "fiore call: error %d: %s\n", code,
               e.value("message", std::string("?")).c_str());
  if (e.contains("data")) std::fprintf(stderr, "%s\n", e["data"].dump(2).c_str());
  if (code <= -32600 && code >= -32700) return kExitBadInput;
  if (code == -32010) return kExitNoSolution;
  return kExitFailure;
}

}  // namespace fiore::apps
