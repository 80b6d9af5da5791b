#pragma once
// Internal helpers shared by core's file readers (mesh, URDF, SRDF). Not part of the public API.

#include <charconv>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fiore::detail {

// Whole file as bytes; std::nullopt if it cannot be opened or read.
std::optional<std::string> readFileBytes(const std::string& path);

// Strict double parse of the whole token (surrounding blanks allowed, a leading '+' allowed).
// Accepts "nan"/"inf" so callers can report non-finite values specifically.
std::optional<double> parseDouble(std::string_view token);

// Splits on blanks (space, tab, CR, LF).
std::vector<std::string_view> splitBlanks(std::string_view text);

// Lower-case extension without the dot ("" if none), e.g. "STL" -> "stl".
std::string lowerExtension(const std::string& path);

// Formats a double so that it reads back exactly.
std::string formatDouble(double value);

}  // namespace fiore::detail
