#pragma once
// The MotionBenchMaker options on a CLI11 command: one registration shared by the
// fiore_bench_mbm executable and `fiore bench mbm`, so both accept the same flags.
// CLI11 is heavy: it is included only by mbm_cli.cpp and the two command lines.

namespace CLI {
class App;
}

namespace fiore::bench {

struct MbmOptions;

// Adds every option of MbmOptions to `command`, bound to `options` (defaults shown in --help).
void addMbmOptions(CLI::App& command, MbmOptions& options);

}  // namespace fiore::bench
