#pragma once
// JSON-RPC 2.0 envelope: parsing one line into requests (single or batch), validating the
// envelope, and building responses. Internal to server/ (nlohmann_json never reaches the
// public headers).

#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace fiore::server::rpc {

using json = nlohmann::json;

// JSON-RPC 2.0 codes, then the server range (-32000..-32099) and LSP's RequestCancelled.
enum Code : int {
  kParseError = -32700,
  kInvalidRequest = -32600,
  kMethodNotFound = -32601,
  kInvalidParams = -32602,
  kInternalError = -32603,
  kBusy = -32000,          // queue or connection limit reached: retry later
  kUnauthorized = -32001,  // TCP without (or with a wrong) token
  kTimedOut = -32002,      // the request's deadline passed (data.moveit_error_code = -6)
  kMessageTooLarge = -32003,
  kShuttingDown = -32004,
  kDomainError = -32010,  // the request was valid but the answer is a failure (data: MoveIt code)
  kCancelled = -32800,
};

// Thrown by method handlers and decoders; becomes the error member of the response.
struct RpcError : std::runtime_error {
  RpcError(int c, std::string message, json d = nullptr)
      : std::runtime_error(std::move(message)), code(c), data(std::move(d)) {}
  int code;
  json data;
};

// MoveIt-coded domain failure: data = {moveit_error_code: {val, name}, ...extra}.
RpcError domainError(int moveitCode, std::string_view moveitName, std::string message,
                     json extra = json::object());

struct Request {
  json id;                    // string, number or null; unset for a notification
  bool notification = false;  // no "id" member: no response, ever
  std::string method;
  json params = json::object();  // absent params become {}
};

// One element of a message: a valid request, or the error response an invalid one gets.
struct Item {
  std::optional<Request> request;
  json errorResponse;  // set when request is empty
};

struct Message {
  bool batch = false;
  std::vector<Item> items;
  json errorResponse;  // whole-message failure (parse error, empty batch); null when none
};

struct Limits {
  int maxDepth = 64;           // nesting of arrays/objects; deeper input is rejected unparsed
  std::size_t maxBatch = 256;  // requests in one batch
};

// Never throws: every malformed input maps to its JSON-RPC error response.
Message parseMessage(std::string_view text, const Limits& limits = {});

// Deepest array/object nesting of the text (strings skipped); stops counting past `stopAt`.
int nestingDepth(std::string_view text, int stopAt);

json makeResult(const json& id, json result);
json makeError(const json& id, int code, std::string_view message, const json& data = nullptr);
json makeError(const json& id, const RpcError& e);

// Id as text for lookups (cancel): the JSON dump of the id.
inline std::string idKey(const json& id) {
  return id.dump();
}

}  // namespace fiore::server::rpc
