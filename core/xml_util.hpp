#pragma once
// Internal to core's XML readers (URDF, SRDF): the shared error form and document parsing.

#include <tinyxml2.h>

#include <string>

#include "core/error.hpp"

namespace fiore::detail {

// Throws Error(code, source, element, reason + " (line N)") with the element's line when known.
[[noreturn]] void failAt(ErrorCode code, const std::string& source, const std::string& element,
                         const std::string& reason, const tinyxml2::XMLElement* at);

// Parses xml into doc and returns its <robot> root. Throws kParseError (malformed XML, with the
// line) or kInvalidModel (another root element), naming source.
const tinyxml2::XMLElement* parseRobotDocument(tinyxml2::XMLDocument& doc, const std::string& xml,
                                               const std::string& source);

}  // namespace fiore::detail
