#pragma once
// Strict base64 (RFC 4648, standard alphabet, '=' padding required; no whitespace).

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fiore::server::detail {

// nullopt (with the reason) on any character outside the alphabet, bad padding or length.
std::optional<std::vector<std::uint8_t>> base64Decode(std::string_view text, std::string* why);
std::string base64Encode(const std::uint8_t* data, std::size_t size);

}  // namespace fiore::server::detail
