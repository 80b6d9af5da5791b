#include "core/error.hpp"

namespace fiore {

std::string_view toString(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument: return "invalid_argument";
    case ErrorCode::kFileNotFound: return "file_not_found";
    case ErrorCode::kParseError: return "parse_error";
    case ErrorCode::kInvalidModel: return "invalid_model";
    case ErrorCode::kMissingInertial: return "missing_inertial";
    case ErrorCode::kInvalidInertial: return "invalid_inertial";
    case ErrorCode::kUnknownMesh: return "unknown_mesh";
    case ErrorCode::kKinematicCycle: return "kinematic_cycle";
    case ErrorCode::kUnknownLink: return "unknown_link";
    case ErrorCode::kUnknownJoint: return "unknown_joint";
    case ErrorCode::kUnknownGroup: return "unknown_group";
    case ErrorCode::kDuplicateName: return "duplicate_name";
    case ErrorCode::kInvalidSpec: return "invalid_spec";
    case ErrorCode::kNoSolution: return "no_solution";
    case ErrorCode::kUnsupported: return "unsupported";
    case ErrorCode::kInternal: return "internal";
  }
  return "unknown";
}

namespace {
std::string compose(const std::string& source, const std::string& element,
                    const std::string& reason) {
  std::string msg;
  if (!source.empty()) msg += source + ": ";
  if (!element.empty()) msg += element + ": ";
  msg += reason;
  return msg;
}
}  // namespace

Error::Error(ErrorCode code, std::string source, std::string element, std::string reason)
    : std::runtime_error(compose(source, element, reason)),
      code_(code),
      source_(std::move(source)),
      element_(std::move(element)),
      reason_(std::move(reason)) {}

}  // namespace fiore
