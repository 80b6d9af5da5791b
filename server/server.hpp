#pragma once
// JSON-RPC 2.0 server: newline-delimited JSON over a Unix domain socket (default) and/or TCP on
// 127.0.0.1 with a token (docs/PROTOCOL.md). One I/O thread frames, parses and validates;
// requests run on a worker pool (each worker with its own collision workspaces) under a
// per-request deadline, can be cancelled by id, and are bounded by the queue and connection
// limits. Nothing a client sends can stop the server; stop() (or SIGINT/SIGTERM) drains it.

#include <cstddef>
#include <memory>
#include <string>

#include "server/service.hpp"

namespace fiore::server {

struct ServerOptions {
  bool unixSocket = true;
  std::string socketPath;  // "" = defaultSocketPath()
  int tcpPort = -1;        // >= 0: also listen on 127.0.0.1:port (0 = any free port)
  std::string token;       // required (non-empty) when tcpPort >= 0
  int workers = 0;         // 0 = one per hardware thread
  std::size_t maxMessageBytes = std::size_t{4} << 20;  // one line, without its newline
  std::size_t maxConnections = 128;
  std::size_t maxQueued = 256;  // requests waiting for a worker; more get "busy" (-32000)
  std::size_t maxQueuedPerConnection = 64;  // queued or running per connection; more: "busy"

  double requestTimeout = 30.0;  // s, default deadline of a request (queue wait included)
  double shutdownGrace = 5.0;    // s that in-flight requests get to finish on stop()
  std::size_t maxPendingOutputBytes = std::size_t{64} << 20;  // per connection; then it is dropped
  bool handleSignals = false;  // stop on SIGINT / SIGTERM (the `fiore serve` command sets it)
};

// $XDG_RUNTIME_DIR/fiore.sock when that directory exists, else /tmp/fiore-<uid>/fiore.sock.
std::string defaultSocketPath();

struct ServerStats {
  std::size_t connections = 0, queued = 0, inFlight = 0;
  std::size_t served = 0, rejectedBusy = 0, cancelled = 0, timedOut = 0;
};

class Server {
 public:
  Server(Service& service, ServerOptions options);
  ~Server();  // stops (gracefully) if still running
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Binds and starts the threads. Throws fiore::Error(kInvalidArgument) naming the problem: a
  // live server on the socket, a path that is not a socket, a directory not owned by the user,
  // TCP without a token, a port in use.
  void start();
  void wait();  // blocks until the server has stopped
  void stop();  // graceful; thread-safe; returns at once (wait() for the end)

  const std::string& socketPath() const;
  int tcpPort() const;  // the bound port (useful with tcpPort = 0), -1 without TCP
  ServerStats stats() const;
  const ServerOptions& options() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fiore::server
