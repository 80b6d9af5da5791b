#pragma once
// A blocking test client over a Unix or TCP socket, POSIX only, with timeouts everywhere so a
// broken server fails the test instead of hanging it.
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace fiore::server::testing {

using nlohmann::json;

class Client {
 public:
  explicit Client(const std::string& unixPath) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, unixPath.c_str(), sizeof(a.sun_path) - 1);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error("connect " + unixPath + ": " + std::strerror(errno));
  }
  explicit Client(int tcpPort) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<unsigned short>(tcpPort));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error(std::string("connect tcp: ") + std::strerror(errno));
  }
  ~Client() { close(); }
  Client(const Client&) = delete;
  Client& operator=(const Client&) = delete;

  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  int fd() const { return fd_; }

  bool sendRaw(std::string_view bytes) {
    std::size_t off = 0;
    while (off < bytes.size()) {
      const ssize_t n = ::send(fd_, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
      if (n <= 0) return false;
      off += static_cast<std::size_t>(n);
    }
    return true;
  }

  // Next line without its newline; "" on EOF or timeout (eof() tells which).
  std::string readLine(double timeout = 30.0) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout);
    for (;;) {
      const auto nl = buf_.find('\n');
      if (nl != std::string::npos) {
        std::string line = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          end - std::chrono::steady_clock::now());
      if (left.count() <= 0) return "";
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) return "";
      char tmp[65536];
      const ssize_t n = ::recv(fd_, tmp, sizeof tmp, 0);
      if (n <= 0) {
        eof_ = true;
        return "";
      }
      buf_.append(tmp, static_cast<std::size_t>(n));
    }
  }
  bool eof() const { return eof_; }

  // True when the server closes the connection within timeout (any pending lines are dropped).
  bool closedByServer(double timeout = 5.0) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout);
    while (std::chrono::steady_clock::now() < end) {
      readLine(0.1);
      if (eof_) return true;
    }
    return false;
  }

  json readJson(double timeout = 30.0) {
    const std::string line = readLine(timeout);
    if (line.empty()) return nullptr;
    return json::parse(line);
  }

  json request(const std::string& method, const json& params, const json& id) {
    json r{{"jsonrpc", "2.0"}, {"method", method}, {"id", id}};
    if (!params.is_null()) r["params"] = params;
    return r;
  }
  // Sends one request and returns the whole response object.
  json call(const std::string& method, const json& params = json::object(), double timeout = 60.0) {
    const int id = ++nextId_;
    sendRaw(request(method, params, id).dump() + "\n");
    return readJson(timeout);
  }

 private:
  int fd_ = -1;
  std::string buf_;
  bool eof_ = false;
  int nextId_ = 0;
};

}  // namespace fiore::server::testing
