#pragma once
// The one error type of fiore. Every failure caused by input from outside (files, requests,
// numbers) is reported as fiore::Error with a specific code and a message that names the
// source (file or request), the element and the reason.

#include <stdexcept>
#include <string>
#include <string_view>

namespace fiore {

enum class ErrorCode {
  kInvalidArgument,  // a value out of its domain (NaN, negative size, wrong length, ...)
  kFileNotFound,     // a named file does not exist or cannot be read
  kParseError,       // malformed XML / JSON / YAML text
  kInvalidModel,     // a URDF/SRDF that parses but is structurally wrong
  kMissingInertial,  // a moving link without <inertial>
  kInvalidInertial,  // negative mass, non-positive-definite or non-physical inertia
  kUnknownMesh,      // a mesh file that is missing or of an unsupported format
  kKinematicCycle,   // the joint graph is not a tree
  kUnknownLink,      // a name that refers to a link the model does not have
  kUnknownJoint,     // a name that refers to a joint the model does not have
  kUnknownGroup,     // an SRDF group name that does not exist
  kDuplicateName,    // two links/joints/objects with one name
  kInvalidSpec,      // a world spec field out of range or of the wrong type
  kNoSolution,       // e.g. inverse kinematics of an unreachable pose
  kUnsupported,      // a valid request for something fiore does not do
  kInternal,         // a broken invariant inside fiore (a bug)
};

// Stable snake_case name of a code, e.g. "missing_inertial"; used in logs and on the wire.
std::string_view toString(ErrorCode code);

class Error : public std::runtime_error {
 public:
  // source: file path or request name ("" if none); element: the offending element or field
  // ("joint 'arm_joint_2'", "beds[1].length"); reason: what is wrong, in plain words.
  Error(ErrorCode code, std::string source, std::string element, std::string reason);

  ErrorCode code() const noexcept { return code_; }
  const std::string& source() const noexcept { return source_; }
  const std::string& element() const noexcept { return element_; }
  const std::string& reason() const noexcept { return reason_; }

 private:
  ErrorCode code_;
  std::string source_;
  std::string element_;
  std::string reason_;
};

}  // namespace fiore
