// fiore_bench_server: figures for the JSON-RPC server on loopback.
//   fiore_bench_server [--quick]
// Every scenario is bounded by a request count and a time budget.
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "server/server.hpp"

namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

class Conn {
 public:
  explicit Conn(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, path.c_str(), sizeof(a.sun_path) - 1);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) std::abort();
  }
  ~Conn() { ::close(fd_); }
  // One request line out, one response line back.
  std::string roundTrip(const std::string& line) {
    std::size_t off = 0;
    while (off < line.size()) {
      const ssize_t n = ::send(fd_, line.data() + off, line.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return "";
      off += static_cast<std::size_t>(n);
    }
    for (;;) {
      const auto nl = buf_.find('\n');
      if (nl != std::string::npos) {
        std::string r = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return r;
      }
      char tmp[65536];
      const ssize_t n = ::recv(fd_, tmp, sizeof tmp, 0);
      if (n <= 0) return "";
      buf_.append(tmp, static_cast<std::size_t>(n));
    }
  }

 private:
  int fd_ = -1;
  std::string buf_;
};

struct Figures {
  double rate = 0, p50 = 0, p99 = 0;  // req/s, microseconds
  std::size_t count = 0, errors = 0;
};

Figures summarize(std::vector<double>& lat, double seconds, std::size_t errors) {
  Figures f;
  f.count = lat.size();
  f.errors = errors;
  if (lat.empty()) return f;
  std::sort(lat.begin(), lat.end());
  f.p50 = lat[lat.size() / 2];
  f.p99 = lat[std::min(lat.size() - 1, lat.size() * 99 / 100)];
  f.rate = static_cast<double>(lat.size()) / seconds;
  return f;
}

// `clients` threads, each with its own connection, issue `line` until the per-client count or
// the time budget runs out.
Figures overSocket(const std::string& path, const std::string& line, int clients,
                   std::size_t perClient, double budget) {
  std::vector<std::vector<double>> lat(static_cast<std::size_t>(clients));
  std::atomic<std::size_t> errors{0};
  const auto t0 = Clock::now();
  const auto end =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(budget));
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      Conn conn(path);
      for (std::size_t k = 0; k < perClient && Clock::now() < end; ++k) {
        const auto a = Clock::now();
        const std::string r = conn.roundTrip(line);
        lat[static_cast<std::size_t>(c)].push_back(
            std::chrono::duration<double, std::micro>(Clock::now() - a).count());
        if (r.find("\"result\"") == std::string::npos) errors++;
      }
    });
  }
  for (auto& t : threads)
    t.join();
  const double secs = std::chrono::duration<double>(Clock::now() - t0).count();
  std::vector<double> all;
  for (auto& l : lat)
    all.insert(all.end(), l.begin(), l.end());
  return summarize(all, secs, errors);
}

Figures inProcess(fiore::server::Service& s, const std::string& line, std::size_t count,
                  double budget) {
  std::vector<double> lat;
  std::size_t errors = 0;
  const auto t0 = Clock::now();
  for (std::size_t k = 0; k < count; ++k) {
    const auto a = Clock::now();
    const std::string r = s.call(line);
    lat.push_back(std::chrono::duration<double, std::micro>(Clock::now() - a).count());
    errors += r.find("\"result\"") == std::string::npos;
    if (std::chrono::duration<double>(Clock::now() - t0).count() > budget) break;
  }
  return summarize(lat, std::chrono::duration<double>(Clock::now() - t0).count(), errors);
}

void print(const char* what, int clients, const Figures& f) {
  std::printf("  %-34s %3d clients  %9.0f req/s  p50 %9.1f us  p99 %9.1f us  (n=%zu%s)\n", what,
              clients, f.rate, f.p50, f.p99, f.count, f.errors ? ", ERRORS" : "");
}

std::string req(const std::string& method, const json& params) {
  return json{{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}}.dump() + "\n";
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const double budget = quick ? 1.0 : 4.0;
  fiore::server::ServiceOptions so;
  so.loadDefaultWorld = true;
  fiore::server::Service service(so);
  const auto dir =
      std::filesystem::temp_directory_path() / ("fiore_bench_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::filesystem::permissions(dir, std::filesystem::perms::owner_all);

  const json home = {{"arm_joint_1", 0.0}, {"arm_joint_2", 1.4},  {"arm_joint_3", -0.7},
                     {"arm_joint_4", 0.0}, {"arm_joint_5", 0.87}, {"arm_joint_6", 1.5707963}};
  const std::string trivial = req("server.health", json::object());
  const std::string fk = req("kin.fk", {{"joints", {0.1, 1.2, -0.5, 0.3, 0.8, -0.2}}});
  const std::string check = req(
      "collision.check",
      {{"backend", "fcl"}, {"states", {{{"base", {{"x", 2.0}, {"y", 1.0}}}, {"joints", home}}}}});
  const std::string plan = req("plan.arm", {{"start_state", {{"joints", home}}},
                                            {"goal", {{"named_state", "stow"}}},
                                            {"allowed_planning_time", 1.0},
                                            {"include_trajectory", false}});
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  std::printf("fiore_bench_server: Unix socket, %u hardware threads%s\n", hw,
              quick ? " (quick)" : "");

  for (int workers : {static_cast<int>(hw), 1}) {
    fiore::server::ServerOptions o;
    o.socketPath = (dir / (workers == 1 ? "one.sock" : "all.sock")).string();
    o.workers = workers;
    fiore::server::Server server(service, o);
    server.start();
    std::printf("\nworkers = %d\n", workers);
    if (workers == static_cast<int>(hw)) {
      print("server.health (I/O thread)", 1, overSocket(o.socketPath, trivial, 1, 20000, budget));
      print("kin.fk (worker pool)", 1, overSocket(o.socketPath, fk, 1, 20000, budget));
      for (int c : {1, 8, 32})
        print("collision.check fcl, 1 state", c,
              overSocket(o.socketPath, check, c, 20000 / static_cast<std::size_t>(c), budget));
    }
    for (int c : {1, 8, 32})
      print("plan.arm home->stow RRTConnect", c,
            overSocket(o.socketPath, plan, c, quick ? 8 : 40, budget * 2));
    server.stop();
    server.wait();
  }

  std::printf(
      "\nsocket overhead (p50 over the socket / p50 of Service::call in process, 1 client)\n");
  {
    fiore::server::ServerOptions o;
    o.socketPath = (dir / "ratio.sock").string();
    fiore::server::Server server(service, o);
    server.start();
    for (const auto& [name, line, n] :
         {std::tuple{"kin.fk", fk, std::size_t{20000}},
          std::tuple{"collision.check", check, std::size_t{20000}},
          std::tuple{"plan.arm", plan, std::size_t{quick ? 10u : 40u}}}) {
      const Figures in = inProcess(service, line, n, budget);
      const Figures sock = overSocket(o.socketPath, line, 1, n, budget);
      std::printf("  %-16s in process p50 %9.1f us   socket p50 %9.1f us   ratio %.2f (+%.1f us)\n",
                  name, in.p50, sock.p50, sock.p50 / in.p50, sock.p50 - in.p50);
    }
    server.stop();
    server.wait();
  }
  std::filesystem::remove_all(dir);
  return 0;
}
