#include "server/detail/framing.hpp"

namespace fiore::server::detail {

void LineFramer::feed(std::string_view bytes, std::vector<Event>& out) {
  while (!bytes.empty()) {
    const std::size_t nl = bytes.find('\n');
    const std::string_view chunk = bytes.substr(0, nl);
    if (skipping_) {
      // Inside an oversized line: drop everything up to its newline.
      if (nl == std::string_view::npos) return;
      skipping_ = false;
      bytes.remove_prefix(nl + 1);
      continue;
    }
    if (buffer_.size() + chunk.size() > max_) {
      Event e;
      e.kind = Event::Kind::kOversized;
      e.bytes = buffer_.size() + chunk.size();
      out.push_back(std::move(e));
      buffer_.clear();
      buffer_.shrink_to_fit();
      skipping_ = nl == std::string_view::npos;
      if (nl == std::string_view::npos) return;
      bytes.remove_prefix(nl + 1);
      continue;
    }
    buffer_.append(chunk);
    if (nl == std::string_view::npos) return;
    bytes.remove_prefix(nl + 1);
    if (!buffer_.empty() && buffer_.back() == '\r') buffer_.pop_back();
    Event e;
    e.line = std::move(buffer_);
    buffer_.clear();
    // Blank lines (keep-alives, a trailing "\r\n\n") are not messages.
    if (e.line.find_first_not_of(" \t\r") != std::string::npos) out.push_back(std::move(e));
  }
}

}  // namespace fiore::server::detail
