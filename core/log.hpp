#pragma once
// Logging through spdlog. Library code logs with fiore::log(); the CLI sets the level
// (--verbose = debug). Kept behind this header so spdlog's templates stay out of most files.

#include <string_view>

namespace fiore::log {

enum class Level { kTrace, kDebug, kInfo, kWarn, kError, kOff };

void setLevel(Level level);
void trace(std::string_view message);
void debug(std::string_view message);
void info(std::string_view message);
void warn(std::string_view message);
void error(std::string_view message);

}  // namespace fiore::log
