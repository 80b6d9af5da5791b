#pragma once
// `fiore serve` and `fiore call`. Parsing lives in main.cpp; these take plain options.
#include <cstddef>
#include <string>

namespace fiore::apps {

struct ServeOptions {
  std::string socketPath;  // "" = fiore::server::defaultSocketPath()
  bool noUnix = false;     // TCP only
  int tcpPort = -1;        // >= 0: also 127.0.0.1:port (needs token)
  std::string token;
  int workers = 0;  // 0 = one per hardware thread
  std::size_t maxMessageBytes = std::size_t{4} << 20;
  std::size_t maxConnections = 128;
  std::size_t maxQueued = 256;
  std::size_t maxQueuedPerConnection = 64;
  double requestTimeout = 30.0;
  bool defaultWorld = false;  // load the embedded default world before accepting clients
  std::string missionsDir = "out/missions";  // mission.start without out_dir writes below it
};
// Runs until SIGINT / SIGTERM; returns an exit code.
int serve(const ServeOptions& options);

struct CallOptions {
  std::string method;
  std::string params = "{}";  // JSON object
  std::string socketPath;     // "" = default socket
  int tcpPort = -1;           // >= 0: connect to 127.0.0.1:port instead
  std::string token;
  double timeout = 120.0;  // s to wait for the answer
};
// Prints the result (pretty JSON) on stdout, or the error on stderr. Exit codes: 0 ok,
// 3 rejected request (-32700..-32600), 4 domain failure (plan/IK), 1 other errors.
int call(const CallOptions& options);

}  // namespace fiore::apps
