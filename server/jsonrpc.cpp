#include "server/detail/jsonrpc.hpp"

namespace fiore::server::rpc {

RpcError domainError(int moveitCode, std::string_view moveitName, std::string message, json extra) {
  json data = extra.is_object() ? std::move(extra) : json::object();
  data["moveit_error_code"] = {{"val", moveitCode}, {"name", std::string(moveitName)}};
  return RpcError(kDomainError, std::move(message), std::move(data));
}

int nestingDepth(std::string_view text, int stopAt) {
  int depth = 0, deepest = 0;
  bool inString = false, escaped = false;
  for (const char c : text) {
    if (inString) {
      if (escaped)
        escaped = false;
      else if (c == '\\')
        escaped = true;
      else if (c == '"')
        inString = false;
      continue;
    }
    if (c == '"')
      inString = true;
    else if (c == '[' || c == '{') {
      if (++depth > deepest) deepest = depth;
      if (deepest > stopAt) return deepest;
    } else if (c == ']' || c == '}')
      --depth;
  }
  return deepest;
}

json makeResult(const json& id, json result) {
  return json{{"jsonrpc", "2.0"}, {"id", id}, {"result", std::move(result)}};
}

json makeError(const json& id, int code, std::string_view message, const json& data) {
  json err{{"code", code}, {"message", std::string(message)}};
  if (!data.is_null()) err["data"] = data;
  return json{{"jsonrpc", "2.0"}, {"id", id}, {"error", std::move(err)}};
}

json makeError(const json& id, const RpcError& e) {
  return makeError(id, e.code, e.what(), e.data);
}

namespace {

// Validates one request object; on failure returns the error response (id echoed when usable).
Item toItem(json&& v) {
  Item item;
  auto bad = [&](const json& id, std::string msg) {
    item.errorResponse = makeError(id, kInvalidRequest, "invalid request: " + msg);
    return std::move(item);
  };
  if (!v.is_object()) return bad(nullptr, std::string("expected an object, got ") + v.type_name());
  json id = nullptr;
  const auto idIt = v.find("id");
  const bool hasId = idIt != v.end();
  if (hasId) {
    // Fractional ids are allowed by the spec (SHOULD NOT); objects, arrays and bools are not.
    if (!(idIt->is_string() || idIt->is_number() || idIt->is_null()))
      return bad(nullptr,
                 std::string("id: must be a string, number or null, got ") + idIt->type_name());
    if (idIt->is_number_float() && !std::isfinite(idIt->get<double>()))
      return bad(nullptr, "id: must be finite");
    if (idIt->is_string() && idIt->get_ref<const std::string&>().size() > 256)
      return bad(nullptr, "id: longer than 256 characters");
    id = *idIt;
  }
  const auto ver = v.find("jsonrpc");
  if (ver == v.end() || !ver->is_string() || *ver != "2.0")
    return bad(id, "jsonrpc: must be the string \"2.0\"");
  const auto m = v.find("method");
  if (m == v.end() || !m->is_string()) return bad(id, "method: must be a string");
  for (const auto& [key, _] : v.items()) {
    if (key != "jsonrpc" && key != "method" && key != "params" && key != "id")
      return bad(id, "unknown member '" + key + "'");
  }
  Request r;
  r.method = m->get<std::string>();
  r.notification = !hasId;
  r.id = id;
  const auto p = v.find("params");
  if (p != v.end()) {
    // Every fiore method takes named parameters; an empty positional list means "none".
    if (p->is_array() && p->empty())
      r.params = json::object();
    else if (!p->is_object())
      return bad(id, std::string("params: must be an object, got ") + p->type_name());
    else
      r.params = std::move(*p);
  }
  item.request = std::move(r);
  return item;
}

}  // namespace

Message parseMessage(std::string_view text, const Limits& limits) {
  Message msg;
  if (nestingDepth(text, limits.maxDepth) > limits.maxDepth) {
    msg.errorResponse = makeError(
        nullptr, kParseError,
        "parse error: nesting deeper than " + std::to_string(limits.maxDepth) + " levels");
    return msg;
  }
  json v;
  try {
    // nlohmann rejects NaN/Infinity tokens and trailing garbage; numbers that overflow to
    // +-inf are caught by the parameter decoders (they require finite values).
    v = json::parse(text.begin(), text.end());
  } catch (const json::exception& e) {
    std::string what = e.what();
    // "[json.exception.parse_error.101] parse error at line 1, column 5: ..." -> drop the tag.
    if (const auto pos = what.find("] "); pos != std::string::npos) what = what.substr(pos + 2);
    msg.errorResponse = makeError(nullptr, kParseError, what);
    return msg;
  }
  if (v.is_array()) {
    msg.batch = true;
    if (v.empty()) {
      msg.errorResponse = makeError(nullptr, kInvalidRequest, "invalid request: empty batch");
      return msg;
    }
    if (v.size() > limits.maxBatch) {
      msg.errorResponse = makeError(nullptr, kInvalidRequest,
                                    "invalid request: batch of " + std::to_string(v.size()) +
                                        " exceeds the limit of " + std::to_string(limits.maxBatch));
      return msg;
    }
    for (auto& e : v)
      msg.items.push_back(toItem(std::move(e)));
    return msg;
  }
  msg.items.push_back(toItem(std::move(v)));
  return msg;
}

}  // namespace fiore::server::rpc
