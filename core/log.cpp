#include "core/log.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace fiore::log {
namespace {
spdlog::logger& logger() {
  // Logs go to stderr so stdout stays for results (JSON, tables).
  static std::shared_ptr<spdlog::logger> instance = [] {
    auto l = spdlog::stderr_color_mt("fiore");
    l->set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
    l->set_level(spdlog::level::info);
    return l;
  }();
  return *instance;
}
}  // namespace

void setLevel(Level level) {
  static constexpr spdlog::level::level_enum map[] = {spdlog::level::trace, spdlog::level::debug,
                                                      spdlog::level::info,  spdlog::level::warn,
                                                      spdlog::level::err,   spdlog::level::off};
  logger().set_level(map[static_cast<int>(level)]);
}
void trace(std::string_view m) {
  logger().trace("{}", m);
}
void debug(std::string_view m) {
  logger().debug("{}", m);
}
void info(std::string_view m) {
  logger().info("{}", m);
}
void warn(std::string_view m) {
  logger().warn("{}", m);
}
void error(std::string_view m) {
  logger().error("{}", m);
}

}  // namespace fiore::log
