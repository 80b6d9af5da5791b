#pragma once
// Internal interface between the transport (server.cpp) and the method implementations
// (service.cpp): JSON in, JSON out, with a per-call deadline and cancellation flag.

#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "server/detail/jsonrpc.hpp"
#include "server/service.hpp"

namespace fiore::server::detail {

using Clock = std::chrono::steady_clock;

struct CallContext {
  const std::atomic<bool>* cancelled = nullptr;
  Clock::time_point deadline = Clock::time_point::max();
  // Throws RpcError(kCancelled) or RpcError(kTimedOut): long methods call it between steps.
  void checkpoint() const;
  double remainingSeconds() const;
};

class ServiceCore {
 public:
  using Handler = std::function<rpc::json(const rpc::json& params, const CallContext& ctx)>;

  explicit ServiceCore(ServiceOptions options);
  ~ServiceCore();

  // Throws RpcError (kMethodNotFound, kInvalidParams, kDomainError, ...). fiore::Error and
  // std::exception from below are translated here, so callers only see RpcError.
  rpc::json dispatch(const std::string& method, const rpc::json& params, const CallContext& ctx);
  bool has(const std::string& method) const { return methods_.count(method) != 0; }
  std::vector<std::string> methods() const;
  // Seconds a method may legitimately take by its own params (plan.arm: its
  // allowed_planning_time times attempts, plus parametrization); nullopt: the server default.
  std::optional<double> deadlineHint(const std::string& method, const rpc::json& params) const;
  bool worldLoaded() const;
  const ServiceOptions& options() const { return options_; }

  // Extension point: the Cartesian approach (plan.approach) and the mission methods
  // (mission.*) register here, next to the built-in methods in service.cpp.
  void registerMethod(std::string name, Handler handler);

  struct State;

 private:
  void registerBuiltins();
  ServiceOptions options_;
  std::map<std::string, Handler> methods_;
  std::unique_ptr<State> state_;
};

}  // namespace fiore::server::detail
