// Transport: asio (standalone) on one I/O thread, a worker pool behind a bounded queue.
// Threading rule: everything that touches a Connection runs on the I/O thread; workers only see
// a Call (request + flags) and post their answer back with asio::post.
#include "server/server.hpp"

#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <asio.hpp>
#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "core/error.hpp"
#include "core/log.hpp"
#include "server/detail/framing.hpp"
#include "server/detail/jsonrpc.hpp"
#include "server/detail/params.hpp"
#include "server/detail/service_core.hpp"

namespace fiore::server {

using detail::Clock;
using rpc::json;
using Socket = asio::generic::stream_protocol::socket;

std::string defaultSocketPath() {
  if (const char* xdg = std::getenv("XDG_RUNTIME_DIR"); xdg && *xdg) {
    struct stat st {};
    if (::stat(xdg, &st) == 0 && S_ISDIR(st.st_mode) && st.st_uid == ::geteuid())
      return std::string(xdg) + "/fiore.sock";
  }
  return "/tmp/fiore-" + std::to_string(::geteuid()) + "/fiore.sock";
}

namespace {

[[noreturn]] void fail(const std::string& element, const std::string& reason) {
  throw Error(ErrorCode::kInvalidArgument, "fiore serve", element, reason);
}

// Constant-time comparison: the token must not leak through response timing.
bool sameToken(const std::string& a, const std::string& b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < a.size(); ++i)
    diff |= static_cast<unsigned char>(a[i] ^ (i < b.size() ? b[i] : 0));
  return diff == 0;
}

// Prepares the socket path: the directory must be the user's own (created 0700 when missing),
// a stale socket is removed, a live one (something accepts on it) is refused.
void prepareSocketPath(const std::string& path) {
  if (path.size() >= sizeof(sockaddr_un{}.sun_path))
    fail("socket '" + path + "'",
         "path longer than " + std::to_string(sizeof(sockaddr_un{}.sun_path) - 1) + " bytes");
  const std::filesystem::path p(path);
  const std::filesystem::path dir = p.has_parent_path() ? p.parent_path() : ".";
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) {
    if (::mkdir(dir.c_str(), 0700) != 0)
      fail("socket directory '" + dir.string() + "'",
           std::string("cannot create: ") + std::strerror(errno));
    ::stat(dir.c_str(), &st);
  }
  if (!S_ISDIR(st.st_mode)) fail("socket directory '" + dir.string() + "'", "not a directory");
  if (st.st_uid != ::geteuid())
    fail("socket directory '" + dir.string() + "'",
         "owned by uid " + std::to_string(st.st_uid) + ", not by you (uid " +
             std::to_string(::geteuid()) + "): others could replace the socket");
  if (::lstat(path.c_str(), &st) != 0) return;  // nothing there
  if (!S_ISSOCK(st.st_mode)) fail("socket '" + path + "'", "exists and is not a socket");
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof(addr.sun_path) - 1);
  const int rc = ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  const int err = errno;
  ::close(fd);
  if (rc == 0) fail("socket '" + path + "'", "another server is listening on it");
  if (err != ECONNREFUSED && err != ENOENT)
    fail("socket '" + path + "'", std::string("cannot probe: ") + std::strerror(err));
  ::unlink(path.c_str());  // stale: left behind by a server that died
}

}  // namespace

struct Connection;

struct Batch {
  std::vector<json> responses;  // filled in completion order; notifications leave no entry
  std::size_t pending = 0;
};

// One request on its way through the pool.
struct Call {
  std::weak_ptr<Connection> conn;
  rpc::Request request;
  Clock::time_point deadline;
  std::atomic<bool> cancelled{false};
  bool responded = false;  // I/O thread only
  std::shared_ptr<Batch> batch;
};

struct Connection : std::enable_shared_from_this<Connection> {
  Connection(Socket s, std::size_t maxLine, bool auth)
      : socket(std::move(s)), framer(maxLine), needsAuth(auth) {}
  Socket socket;
  detail::LineFramer framer;
  std::array<char, 65536> readBuffer{};
  std::deque<std::string> outbox;
  std::size_t outBytes = 0;
  bool writing = false;
  bool readClosed = false;  // EOF, shutdown or auth failure: answer what is in flight, then close
  bool closed = false;
  bool needsAuth = false;
  std::map<std::string, std::shared_ptr<Call>> inflight;  // by id key; notifications not listed
  std::size_t active = 0;  // calls of this connection queued or running (notifications too)
};

struct Server::Impl {
  Impl(Service& s, ServerOptions o) : service(s.core()), options(std::move(o)) {}

  detail::ServiceCore& service;
  ServerOptions options;
  asio::io_context io;
  std::unique_ptr<asio::local::stream_protocol::acceptor> unixAcceptor;
  std::unique_ptr<asio::ip::tcp::acceptor> tcpAcceptor;
  std::unique_ptr<asio::signal_set> signals;
  std::string socketPath;
  ino_t socketInode = 0;
  int boundPort = -1;
  std::set<std::shared_ptr<Connection>> connections;
  std::thread ioThread;
  std::vector<std::thread> workers;
  Clock::time_point started = Clock::now();

  std::mutex queueMutex;
  std::condition_variable queueCv;
  std::deque<std::shared_ptr<Call>> queue;
  bool workersStop = false;

  std::atomic<std::size_t> inFlight{0}, served{0}, busy{0}, cancelledCount{0}, timedOut{0};
  std::atomic<std::size_t> connectionCount{0};
  std::atomic<bool> stopping{false};
  bool running = false;
  std::mutex runMutex;
  std::condition_variable runCv;
  bool finished = false;

  // ---- lifecycle ---------------------------------------------------------------------------

  void start() {
    if (options.workers <= 0)
      options.workers = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    if (options.maxMessageBytes < 64) fail("max message size", "must be at least 64 bytes");
    if (!options.unixSocket && options.tcpPort < 0)
      fail("transport", "neither a Unix socket nor TCP");
    if (options.tcpPort >= 0 && options.token.empty())
      fail("--token", "TCP needs a token: any local user can connect to 127.0.0.1");
    if (options.tcpPort > 65535) fail("--tcp", "port out of range");
    if (options.unixSocket) {
      socketPath = options.socketPath.empty() ? defaultSocketPath() : options.socketPath;
      prepareSocketPath(socketPath);
      unixAcceptor = std::make_unique<asio::local::stream_protocol::acceptor>(io);
      asio::local::stream_protocol::endpoint ep(socketPath);
      unixAcceptor->open(ep.protocol());
      std::error_code ec;
      unixAcceptor->bind(ep, ec);
      if (ec) fail("socket '" + socketPath + "'", "bind: " + ec.message());
      // 0660: the user and their group; the owned directory keeps everyone else out too.
      ::chmod(socketPath.c_str(), 0660);
      struct stat st {};
      if (::stat(socketPath.c_str(), &st) == 0) socketInode = st.st_ino;
      unixAcceptor->listen(asio::socket_base::max_listen_connections);
    }
    if (options.tcpPort >= 0) {
      tcpAcceptor = std::make_unique<asio::ip::tcp::acceptor>(io);
      const asio::ip::tcp::endpoint ep(asio::ip::address_v4::loopback(),
                                       static_cast<unsigned short>(options.tcpPort));
      std::error_code ec;
      tcpAcceptor->open(ep.protocol(), ec);
      if (!ec) tcpAcceptor->set_option(asio::socket_base::reuse_address(true), ec);
      if (!ec) tcpAcceptor->bind(ep, ec);
      if (!ec) tcpAcceptor->listen(asio::socket_base::max_listen_connections, ec);
      if (ec) {
        removeSocketFile();
        fail("--tcp " + std::to_string(options.tcpPort),
             "cannot listen on 127.0.0.1: " + ec.message());
      }
      boundPort = tcpAcceptor->local_endpoint().port();
    }
    if (options.handleSignals) {
      signals = std::make_unique<asio::signal_set>(io, SIGINT, SIGTERM);
      signals->async_wait([this](const std::error_code& ec, int sig) {
        if (ec) return;
        log::info("fiore serve: signal " + std::to_string(sig) + ", shutting down");
        beginShutdown();
      });
    }
    // A client that vanishes while we write must not kill the process.
    std::signal(SIGPIPE, SIG_IGN);
    if (unixAcceptor) acceptUnix();
    if (tcpAcceptor) acceptTcp();
    for (int i = 0; i < options.workers; ++i)
      workers.emplace_back([this] { workerLoop(); });
    running = true;
    ioThread = std::thread([this] {
      io.run();
      {
        std::lock_guard lock(runMutex);
        finished = true;
      }
      runCv.notify_all();
    });
  }

  void removeSocketFile() {
    if (socketPath.empty()) return;
    // Only our own socket: a newer server may have replaced a file we consider stale.
    struct stat st {};
    if (::lstat(socketPath.c_str(), &st) == 0 && st.st_ino == socketInode)
      ::unlink(socketPath.c_str());
  }

  void stop() {
    if (!running) return;
    asio::post(io, [this] { beginShutdown(); });
  }

  void wait() {
    if (!running) return;
    {
      std::unique_lock lock(runMutex);
      runCv.wait(lock, [this] { return finished; });
    }
    if (ioThread.joinable()) ioThread.join();
    {
      std::lock_guard lock(queueMutex);
      workersStop = true;
    }
    queueCv.notify_all();
    for (auto& w : workers)
      w.join();
    workers.clear();
    removeSocketFile();
    running = false;
  }

  // I/O thread.
  void beginShutdown() {
    if (stopping.exchange(true)) return;
    std::error_code ec;
    if (unixAcceptor) unixAcceptor->close(ec);
    if (tcpAcceptor) tcpAcceptor->close(ec);
    if (signals) signals->cancel(ec);
    for (const auto& c : connections) {
      c->readClosed = true;
      c->socket.shutdown(asio::socket_base::shutdown_receive, ec);
    }
    const auto graceEnd = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                             std::chrono::duration<double>(options.shutdownGrace));
    drainTick(graceEnd, false);
  }

  // Polls until in-flight work is done (or the grace period is over: then cancels it), lets the
  // outboxes drain, closes everything and ends the I/O loop.
  void drainTick(Clock::time_point graceEnd, bool cancelledRest) {
    const bool idle = inFlight.load() == 0;
    if (!idle && Clock::now() > graceEnd && !cancelledRest) {
      for (const auto& c : connections) {
        for (auto& [key, call] : std::map(c->inflight)) {
          call->cancelled = true;
          respond(call, rpc::makeError(call->request.id, rpc::kShuttingDown,
                                       "server shutting down: request cancelled"));
        }
      }
      cancelledRest = true;
    }
    bool flushed = true;
    for (const auto& c : connections)
      flushed = flushed && c->outbox.empty();
    if ((idle || cancelledRest) && (flushed || Clock::now() > graceEnd + std::chrono::seconds(1))) {
      for (const auto& c : std::set(connections))
        closeConnection(c);
      asio::post(io, [this] { io.stop(); });
      return;
    }
    auto timer = std::make_shared<asio::steady_timer>(io, std::chrono::milliseconds(10));
    timer->async_wait([this, timer, graceEnd, cancelledRest](const std::error_code&) {
      drainTick(graceEnd, cancelledRest);
    });
  }

  // ---- accepting -----------------------------------------------------------------------------

  void acceptUnix() {
    unixAcceptor->async_accept(
        [this](const std::error_code& ec, asio::local::stream_protocol::socket s) {
          if (ec) {
            if (ec != asio::error::operation_aborted && !stopping) acceptUnix();
            return;
          }
          const auto proto = asio::generic::stream_protocol(AF_UNIX, SOCK_STREAM);
          Socket g(io, proto, s.release());
          admit(std::move(g), false);
          acceptUnix();
        });
  }

  void acceptTcp() {
    tcpAcceptor->async_accept([this](const std::error_code& ec, asio::ip::tcp::socket s) {
      if (ec) {
        if (ec != asio::error::operation_aborted && !stopping) acceptTcp();
        return;
      }
      std::error_code ignore;
      s.set_option(asio::ip::tcp::no_delay(true), ignore);
      const auto proto = asio::generic::stream_protocol(AF_INET, SOCK_STREAM);
      Socket g(io, proto, s.release());
      admit(std::move(g), true);
      acceptTcp();
    });
  }

  void admit(Socket s, bool tcp) {
    auto c = std::make_shared<Connection>(std::move(s), options.maxMessageBytes, tcp);
    connections.insert(c);
    connectionCount = connections.size();
    if (connections.size() > options.maxConnections || stopping) {
      // Tell the client why before closing, so a retry loop knows to back off.
      c->readClosed = true;
      busy++;
      send(c, rpc::makeError(nullptr, stopping ? rpc::kShuttingDown : rpc::kBusy,
                             stopping ? "server shutting down"
                                      : "server busy: " + std::to_string(options.maxConnections) +
                                            " connections open")
                  .dump());
      return;
    }
    read(c);
  }

  // ---- reading and dispatch
  // ----------------------------------------------------------------------

  void read(const std::shared_ptr<Connection>& c) {
    c->socket.async_read_some(
        asio::buffer(c->readBuffer), [this, c](const std::error_code& ec, std::size_t n) {
          if (c->closed) return;
          if (ec) {
            // EOF (or shutdown): a partial line is a truncated message; say so if anyone listens.
            if (c->framer.pending() > 0 && !c->framer.skipping())
              send(c, rpc::makeError(nullptr, rpc::kParseError,
                                     "parse error: truncated message (" +
                                         std::to_string(c->framer.pending()) +
                                         " bytes without a terminating newline at end of stream)")
                          .dump());
            c->readClosed = true;
            // EOF after a half-close (shutdown(SHUT_WR)) still wants its answers; after a full
            // close (POLLHUP: Unix sockets report it) nobody will read them.
            pollfd p{c->socket.native_handle(), POLLRDHUP, 0};
            const bool hungUp = ::poll(&p, 1, 0) > 0 && (p.revents & (POLLHUP | POLLERR));
            if (hungUp || (ec != asio::error::eof && ec != asio::error::operation_aborted)) {
              // Reset by peer: nobody will read the answers. Cancel what it left behind.
              closeConnection(c);
              return;
            }
            maybeClose(c);
            return;
          }
          std::vector<detail::LineFramer::Event> events;
          c->framer.feed(std::string_view(c->readBuffer.data(), n), events);
          for (auto& e : events) {
            if (c->readClosed) break;
            if (e.kind == detail::LineFramer::Event::Kind::kOversized) {
              send(c, rpc::makeError(nullptr, rpc::kMessageTooLarge,
                                     "message too large: more than " +
                                         std::to_string(options.maxMessageBytes) +
                                         " bytes before the newline; it was discarded",
                                     json{{"max_message_bytes", options.maxMessageBytes}})
                          .dump());
              continue;
            }
            handleLine(c, e.line);
          }
          if (!c->readClosed && !stopping)
            read(c);
          else
            maybeClose(c);
        });
  }

  void handleLine(const std::shared_ptr<Connection>& c, const std::string& line) {
    rpc::Message msg = rpc::parseMessage(line);
    if (!msg.errorResponse.is_null()) {
      if (c->needsAuth) return refuseAuth(c, nullptr);
      send(c, msg.errorResponse.dump());
      return;
    }
    std::shared_ptr<Batch> batch;
    if (msg.batch) batch = std::make_shared<Batch>();
    std::vector<json> immediate;  // batch answers known now (invalid items, inline methods)
    for (auto& item : msg.items) {
      if (!item.request) {
        if (c->needsAuth) return refuseAuth(c, nullptr);
        if (batch)
          immediate.push_back(std::move(item.errorResponse));
        else
          send(c, item.errorResponse.dump());
        continue;
      }
      rpc::Request& r = *item.request;
      if (c->needsAuth) {
        // TCP: the first request authenticates, by method "auth" or a "token" member of params.
        const auto tok = r.params.find("token");
        if (tok == r.params.end() || !tok->is_string() ||
            !sameToken(tok->get<std::string>(), options.token))
          return refuseAuth(c, r.id);
        c->needsAuth = false;
        if (r.method == "auth") {
          if (!r.notification) {
            json res = rpc::makeResult(r.id, json{{"authenticated", true}});
            if (batch)
              immediate.push_back(std::move(res));
            else
              send(c, res.dump());
          }
          continue;
        }
        r.params.erase("token");
      } else if (r.method == "auth") {
        json res = rpc::makeResult(r.id, json{{"authenticated", true}});
        if (!r.notification) {
          if (batch)
            immediate.push_back(std::move(res));
          else
            send(c, res.dump());
        }
        continue;
      }
      if (auto inl = inlineMethod(c, r)) {
        if (!r.notification) {
          if (batch)
            immediate.push_back(std::move(*inl));
          else
            send(c, inl->dump());
        }
        continue;
      }
      if (!service.has(r.method)) {
        json err =
            rpc::makeError(r.id, rpc::kMethodNotFound, "method not found: '" + r.method + "'");
        if (!r.notification) {
          if (batch)
            immediate.push_back(std::move(err));
          else
            send(c, err.dump());
        }
        continue;
      }
      const std::string key = rpc::idKey(r.id);
      if (!r.notification && c->inflight.count(key)) {
        json err = rpc::makeError(
            r.id, rpc::kInvalidRequest,
            "invalid request: id " + key + " is already in flight on this connection");
        if (batch)
          immediate.push_back(std::move(err));
        else
          send(c, err.dump());
        continue;
      }
      auto call = std::make_shared<Call>();
      call->conn = c;
      double timeout = options.requestTimeout;
      if (const auto hint = service.deadlineHint(r.method, r.params))
        timeout = std::max(timeout, *hint);
      call->deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>(timeout));
      call->request = std::move(r);
      call->batch = batch;
      // One connection cannot fill the shared queue and starve the others.
      if (c->active >= options.maxQueuedPerConnection) {
        busy++;
        if (!call->request.notification) {
          json err = rpc::makeError(
              call->request.id, rpc::kBusy,
              "connection busy: " + std::to_string(options.maxQueuedPerConnection) +
                  " requests of this connection are queued or running; wait for answers",
              json{{"max_queued_per_connection", options.maxQueuedPerConnection}});
          if (batch)
            immediate.push_back(std::move(err));
          else
            send(c, err.dump());
        }
        continue;
      }
      if (!enqueue(call)) {
        busy++;
        if (!call->request.notification) {
          json err = rpc::makeError(
              call->request.id, rpc::kBusy,
              "server busy: " + std::to_string(options.maxQueued) + " requests queued; retry later",
              json{{"max_queued", options.maxQueued}});
          if (batch)
            immediate.push_back(std::move(err));
          else
            send(c, err.dump());
        }
        continue;
      }
      c->active++;
      if (!call->request.notification) c->inflight[key] = call;
      if (batch) batch->pending++;
    }
    if (batch) {
      for (auto& j : immediate)
        batch->responses.push_back(std::move(j));
      if (batch->pending == 0 && !batch->responses.empty()) flushBatch(c, *batch);
    }
  }

  void refuseAuth(const std::shared_ptr<Connection>& c, const json& id) {
    send(c, rpc::makeError(id, rpc::kUnauthorized,
                           "unauthorized: the first message on TCP must carry the server token "
                           "(method \"auth\" or params.token)")
                .dump());
    c->readClosed = true;
    maybeClose(c);
  }

  // server.info, server.health and cancel answer on the I/O thread: they must work even
  // when every worker is busy.
  std::optional<json> inlineMethod(const std::shared_ptr<Connection>& c, const rpc::Request& r) {
    try {
      if (r.method == "server.info") {
        detail::decodeNoParams(r.params);
        json methods = service.methods();
        for (const char* m : {"server.info", "server.health", "cancel", "auth"})
          methods.push_back(m);
        return rpc::makeResult(
            r.id, json{{"name", "fiore"},
                       {"version", FIORE_VERSION},
                       {"protocol", "jsonrpc-2.0, newline-delimited"},
                       {"methods", methods},
                       {"workers", options.workers},
                       {"transport", {{"unix", socketPath}, {"tcp_port", boundPort}}},
                       {"limits",
                        {{"max_message_bytes", options.maxMessageBytes},
                         {"max_connections", options.maxConnections},
                         {"max_queued", options.maxQueued},
                         {"max_queued_per_connection", options.maxQueuedPerConnection},
                         {"request_timeout", options.requestTimeout},
                         {"max_planning_time", service.options().maxPlanningTime},
                         {"max_collision_states", service.options().maxCollisionStates}}},
                       {"backends", {"fcl", "bullet", "sphere"}}});
      }
      if (r.method == "server.health") {
        detail::decodeNoParams(r.params);
        std::size_t queued;
        {
          std::lock_guard lock(queueMutex);
          queued = queue.size();
        }
        return rpc::makeResult(
            r.id, json{{"status", stopping ? "stopping" : "ok"},
                       {"uptime", std::chrono::duration<double>(Clock::now() - started).count()},
                       {"connections", connections.size()},
                       {"queued", queued},
                       {"in_flight", inFlight.load()},
                       {"served", served.load()},
                       {"rejected_busy", busy.load()},
                       {"cancelled", cancelledCount.load()},
                       {"timed_out", timedOut.load()},
                       {"world_loaded", service.worldLoaded()}});
      }
      if (r.method == "cancel") {
        const json target = detail::decodeCancel(r.params);
        const auto it = c->inflight.find(rpc::idKey(target));
        bool found = false;
        if (it != c->inflight.end()) {
          found = true;
          auto call = it->second;
          call->cancelled = true;
          cancelledCount++;
          respond(call, rpc::makeError(call->request.id, rpc::kCancelled, "request cancelled"));
        }
        return rpc::makeResult(r.id, json{{"cancelled", found}, {"id", target}});
      }
    } catch (const rpc::RpcError& e) {
      return rpc::makeError(r.id, e);
    }
    return std::nullopt;
  }

  bool enqueue(const std::shared_ptr<Call>& call) {
    {
      std::lock_guard lock(queueMutex);
      if (queue.size() >= options.maxQueued) return false;
      queue.push_back(call);
      inFlight++;
    }
    queueCv.notify_one();
    return true;
  }

  // ---- workers
  // -----------------------------------------------------------------------------------

  void workerLoop() {
    for (;;) {
      std::shared_ptr<Call> call;
      {
        std::unique_lock lock(queueMutex);
        queueCv.wait(lock, [this] { return workersStop || !queue.empty(); });
        if (queue.empty()) return;
        call = std::move(queue.front());
        queue.pop_front();
      }
      json response;
      const rpc::Request& r = call->request;
      if (call->cancelled || call->conn.expired()) {
        response = nullptr;  // answered already (cancel) or nobody is listening
      } else {
        detail::CallContext ctx{&call->cancelled, call->deadline};
        try {
          ctx.checkpoint();  // queue wait counts toward the deadline
          response = rpc::makeResult(r.id, service.dispatch(r.method, r.params, ctx));
        } catch (const rpc::RpcError& e) {
          if (e.code == rpc::kTimedOut) timedOut++;
          response = rpc::makeError(r.id, e);
        } catch (const std::exception& e) {
          response =
              rpc::makeError(r.id, rpc::kInternalError, std::string("internal error: ") + e.what());
        }
      }
      served++;
      asio::post(io, [this, call, response = std::move(response)]() mutable {
        if (auto c = call->conn.lock()) c->active--;
        if (!response.is_null())
          respond(call, std::move(response));
        else
          finishCall(call);
        inFlight--;
      });
    }
  }

  // ---- responses (I/O thread)
  // --------------------------------------------------------------------

  // Delivers the one response of a call; later attempts (worker after a cancel) are dropped.
  void respond(const std::shared_ptr<Call>& call, json response) {
    if (call->responded) return;
    call->responded = true;
    auto c = call->conn.lock();
    if (c && !call->request.notification) c->inflight.erase(rpc::idKey(call->request.id));
    if (!c || c->closed) return;
    if (call->batch) {
      if (!call->request.notification) call->batch->responses.push_back(std::move(response));
      if (--call->batch->pending == 0 && !call->batch->responses.empty())
        flushBatch(c, *call->batch);
    } else if (!call->request.notification) {
      send(c, response.dump());
    }
  }

  // Worker finished a call that was already answered (cancelled): account for it.
  void finishCall(const std::shared_ptr<Call>& call) {
    if (auto c = call->conn.lock()) maybeClose(c);
  }

  void flushBatch(const std::shared_ptr<Connection>& c, Batch& b) {
    send(c, json(std::move(b.responses)).dump());
    b.responses.clear();
  }

  void send(const std::shared_ptr<Connection>& c, std::string text) {
    if (c->closed) return;
    text.push_back('\n');
    c->outBytes += text.size();
    if (c->outBytes > options.maxPendingOutputBytes) {
      // A client that sends but never reads would make us buffer without bound.
      closeConnection(c);
      return;
    }
    c->outbox.push_back(std::move(text));
    if (!c->writing) writeNext(c);
  }

  void writeNext(const std::shared_ptr<Connection>& c) {
    if (c->outbox.empty() || c->closed) {
      c->writing = false;
      maybeClose(c);
      return;
    }
    c->writing = true;
    asio::async_write(c->socket, asio::buffer(c->outbox.front()),
                      [this, c](const std::error_code& ec, std::size_t n) {
                        if (c->closed) return;
                        if (ec) {
                          closeConnection(c);
                          return;
                        }
                        c->outBytes -= n;
                        c->outbox.pop_front();
                        writeNext(c);
                      });
  }

  // Closes a connection whose input is over once its answers are written.
  void maybeClose(const std::shared_ptr<Connection>& c) {
    if (c->closed || !c->readClosed || c->writing || !c->outbox.empty()) return;
    if (!c->inflight.empty()) return;
    closeConnection(c);
  }

  void closeConnection(const std::shared_ptr<Connection>& c) {
    if (c->closed) return;
    c->closed = true;
    // A client that went away costs nothing more: its queued calls are skipped and its
    // running ones stop at their next checkpoint.
    for (auto& [key, call] : c->inflight) {
      call->cancelled = true;
      call->responded = true;
    }
    c->inflight.clear();
    std::error_code ec;
    c->socket.shutdown(asio::socket_base::shutdown_both, ec);
    c->socket.close(ec);
    connections.erase(c);
    connectionCount = connections.size();
  }
};

Server::Server(Service& service, ServerOptions options)
    : impl_(std::make_unique<Impl>(service, std::move(options))) {}

Server::~Server() {
  if (impl_->running) {
    impl_->stop();
    impl_->wait();
  }
}

void Server::start() {
  impl_->start();
}
void Server::wait() {
  impl_->wait();
}
void Server::stop() {
  impl_->stop();
}
const std::string& Server::socketPath() const {
  return impl_->socketPath;
}
int Server::tcpPort() const {
  return impl_->boundPort;
}
const ServerOptions& Server::options() const {
  return impl_->options;
}

ServerStats Server::stats() const {
  ServerStats s;
  s.connections = impl_->connectionCount.load();
  {
    std::lock_guard lock(impl_->queueMutex);
    s.queued = impl_->queue.size();
  }
  s.inFlight = impl_->inFlight.load();
  s.served = impl_->served.load();
  s.rejectedBusy = impl_->busy.load();
  s.cancelled = impl_->cancelledCount.load();
  s.timedOut = impl_->timedOut.load();
  return s;
}

}  // namespace fiore::server
