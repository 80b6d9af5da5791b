// libFuzzer target: bytes -> line framing -> JSON-RPC envelope -> every method's parameter
// decoder. Any crash, sanitizer report or exception other than RpcError is a bug: a client
// must never be able to take the server down. Built by run_fuzz.sh with clang.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "server/detail/framing.hpp"
#include "server/detail/jsonrpc.hpp"
#include "server/detail/params.hpp"

using namespace fiore::server;

namespace {

void decode(const std::string& method, const rpc::json& p) {
  using namespace fiore::server::detail;
  if (method == "world.load")
    decodeWorldLoad(p);
  else if (method == "world.describe")
    decodeWorldDescribe(p);
  else if (method == "robot.set_state")
    decodeSetState(p);
  else if (method == "scene.add_object")
    decodeAddObject(p);
  else if (method == "scene.move_object")
    decodeMoveObject(p);
  else if (method == "scene.remove_object")
    decodeRemoveObject(p);
  else if (method == "kin.fk")
    decodeFk(p);
  else if (method == "kin.ik")
    decodeIk(p);
  else if (method == "collision.check")
    decodeCollisionCheck(p, 10000);
  else if (method == "plan.arm")
    decodePlanArm(p, 60.0);
  else if (method == "plan.base")
    decodePlanBase(p);
  else if (method == "perception.detect")
    decodeDetect(p, 1 << 20);
  else if (method == "cancel")
    decodeCancel(p);
  else if (method == "mission.start")
    decodeMissionStart(p);
  else if (method == "mission.status" || method == "mission.cancel")
    decodeMissionId(p);
  else
    decodeNoParams(p);
}

const char* const kMethods[] = {"world.load",
                                "world.describe",
                                "robot.set_state",
                                "scene.add_object",
                                "scene.move_object",
                                "scene.remove_object",
                                "kin.fk",
                                "kin.ik",
                                "collision.check",
                                "plan.arm",
                                "plan.base",
                                "perception.detect",
                                "cancel",
                                "mission.start",
                                "mission.status",
                                "server.info"};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  detail::LineFramer framer(1 << 16);
  std::vector<detail::LineFramer::Event> events;
  // Two feeds: framing must not depend on where the reads split the stream.
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  framer.feed(all.substr(0, size / 2), events);
  framer.feed(all.substr(size / 2), events);
  for (const auto& e : events) {
    if (e.kind != detail::LineFramer::Event::Kind::kLine) continue;
    const rpc::Message msg = rpc::parseMessage(e.line);
    for (const auto& item : msg.items) {
      if (!item.request) continue;
      const auto& r = *item.request;
      // Known method: its decoder; unknown: a decoder picked by the name's length, so every
      // decoder sees arbitrary params too.
      std::string method = r.method;
      bool known = false;
      for (const char* m : kMethods)
        known = known || method == m;
      if (!known) method = kMethods[method.size() % (sizeof kMethods / sizeof *kMethods)];
      try {
        decode(method, r.params);
      } catch (const rpc::RpcError& err) {
        (void)rpc::makeError(r.id, err).dump();
      }
      (void)rpc::makeResult(r.id, r.params).dump();
    }
  }
  return 0;
}
