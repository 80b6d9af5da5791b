#pragma once
// Exit codes of the `fiore` command (documented in README.md).
namespace fiore::apps {
inline constexpr int kExitOk = 0;          // success
inline constexpr int kExitFailure = 1;     // the job ran but did not succeed (e.g. test failed)
inline constexpr int kExitUsage = 2;       // bad command line
inline constexpr int kExitBadInput = 3;    // a file or value from outside was rejected
inline constexpr int kExitNoSolution = 4;  // a well-formed query has no answer (IK, plan)
inline constexpr int kExitInternal = 70;   // a bug in fiore (broken invariant)
}  // namespace fiore::apps
