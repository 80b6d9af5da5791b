#pragma once
// Newline-delimited framing: one JSON-RPC message per line ("\n", an optional "\r" before it is
// dropped). A line longer than the limit is reported once and then skipped up to its newline,
// so one oversized message costs the client that message, not the connection.

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace fiore::server::detail {

class LineFramer {
 public:
  explicit LineFramer(std::size_t maxLineBytes) : max_(maxLineBytes) {}

  struct Event {
    enum class Kind { kLine, kOversized } kind = Kind::kLine;
    std::string line;       // kLine: the message without its newline
    std::size_t bytes = 0;  // kOversized: bytes seen of the line when it crossed the limit
  };

  // Appends bytes; complete lines (and at most one oversized notice per long line) go to out.
  void feed(std::string_view bytes, std::vector<Event>& out);
  // Bytes of an unfinished line held back (a truncated message at EOF).
  std::size_t pending() const { return buffer_.size(); }
  bool skipping() const { return skipping_; }
  std::size_t maxLineBytes() const { return max_; }

 private:
  std::size_t max_;
  std::string buffer_;
  bool skipping_ = false;
};

}  // namespace fiore::server::detail
