#pragma once
// SRDF-style semantic extras for a Model: planning groups, named states, end effectors and
// disabled collision pairs (MoveIt's SRDF format), parsed with tinyxml2.

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "core/model.hpp"

namespace fiore {

struct PlanningGroup {
  std::string name;
  std::vector<std::string> joints;
  std::vector<std::string> links;
  std::vector<std::pair<std::string, std::string>> chains;  // (base_link, tip_link)
  std::vector<std::string> subgroups;
};

struct NamedState {
  std::string name;
  std::string group;
  std::map<std::string, double> jointValues;
};

struct EndEffector {
  std::string name;
  std::string parentLink;
  std::string group;
  std::string parentGroup;
};

struct DisabledCollision {
  std::string link1, link2, reason;
};

struct Srdf {
  std::string robotName;
  std::vector<PlanningGroup> groups;
  std::vector<NamedState> namedStates;
  std::vector<EndEffector> endEffectors;
  std::vector<DisabledCollision> disabledCollisions;
  std::vector<std::string> passiveJoints;

  const PlanningGroup* findGroup(const std::string& name) const;
  const NamedState* findState(const std::string& name, const std::string& group = "") const;
};

// Parse; when `model` is given, every link / joint / group name is checked against it
// (kUnknownLink, kUnknownJoint, kUnknownGroup). Bad XML: kParseError. Missing file:
// kFileNotFound.
Srdf loadSrdfFile(const std::string& path, const Model* model = nullptr);
Srdf loadSrdfString(const std::string& xml, const std::string& sourceName,
                    const Model* model = nullptr);

// The movable joints (indices into model.joints, in chain order root -> tip) of a group,
// resolving chains, links, joints and subgroups. Throws kUnknownGroup.
// Movable = has a qIndex (revolute/continuous/prismatic, not mimic) and is not a passive joint.
// A chain contributes the joints between base_link and tip_link (not the base's own parent
// joint); a <link> contributes its parent joint. The result is sorted in q (tree) order.
std::vector<int> groupJointIndices(const Model& model, const Srdf& srdf, const std::string& group);

// Values of a named state for the given group joints (order of `jointIndices`). Throws
// kInvalidArgument if the state is unknown or does not give a value for every joint. When
// several groups have a state of this name, the first one covering every joint is used.
Eigen::VectorXd namedStatePositions(const Model& model, const Srdf& srdf, const std::string& state,
                                    const std::vector<int>& jointIndices);

}  // namespace fiore
