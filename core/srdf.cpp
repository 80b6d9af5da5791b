#include "core/srdf.hpp"

#include <tinyxml2.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <set>

#include "core/error.hpp"
#include "core/text_util.hpp"
#include "core/xml_util.hpp"

namespace fiore {
using tinyxml2::XMLElement;

const PlanningGroup* Srdf::findGroup(const std::string& name) const {
  for (const auto& g : groups) {
    if (g.name == name) return &g;
  }
  return nullptr;
}

const NamedState* Srdf::findState(const std::string& name, const std::string& group) const {
  for (const auto& s : namedStates) {
    if (s.name == name && (group.empty() || s.group == group)) return &s;
  }
  return nullptr;
}

namespace {

std::string quoted(const std::string& kind, const std::string& name) {
  return kind + " '" + name + "'";
}

struct Ctx {
  std::string source;
  [[noreturn]] void fail(ErrorCode code, const std::string& element, const std::string& reason,
                         const XMLElement* at) const {
    detail::failAt(code, source, element, reason, at);
  }
  // Required, non-empty attribute.
  std::string need(const XMLElement* e, const char* name, const std::string& element) const {
    const char* v = e->Attribute(name);
    if (v == nullptr || *v == '\0') {
      fail(ErrorCode::kInvalidModel, element,
           std::string("<") + e->Name() + "> lacks attribute '" + name + "'", e);
    }
    return v;
  }
};

void parseGroup(const Ctx& ctx, const XMLElement* g, Srdf& srdf) {
  PlanningGroup group;
  group.name = ctx.need(g, "name", "group");
  const std::string el = quoted("group", group.name);
  if (srdf.findGroup(group.name)) {
    ctx.fail(ErrorCode::kDuplicateName, el, "two groups have this name", g);
  }
  for (const XMLElement* c = g->FirstChildElement(); c; c = c->NextSiblingElement()) {
    const std::string tag = c->Name();
    if (tag == "joint") {
      group.joints.push_back(ctx.need(c, "name", el + " <joint>"));
    } else if (tag == "link") {
      group.links.push_back(ctx.need(c, "name", el + " <link>"));
    } else if (tag == "chain") {
      group.chains.emplace_back(ctx.need(c, "base_link", el + " <chain>"),
                                ctx.need(c, "tip_link", el + " <chain>"));
    } else if (tag == "group") {
      group.subgroups.push_back(ctx.need(c, "name", el + " <group>"));
    } else if (tag == "passive_joint") {
      // Not MoveIt's placement (it is top-level there), but found in real files (Panda).
      srdf.passiveJoints.push_back(ctx.need(c, "name", el + " <passive_joint>"));
    }
  }
  srdf.groups.push_back(std::move(group));
}

void parseState(const Ctx& ctx, const XMLElement* s, Srdf& srdf) {
  NamedState state;
  state.name = ctx.need(s, "name", "group_state");
  const std::string el = quoted("group_state", state.name);
  state.group = ctx.need(s, "group", el);
  if (srdf.findState(state.name, state.group)) {
    ctx.fail(ErrorCode::kDuplicateName, el,
             "group '" + state.group + "' already has a state with this name", s);
  }
  for (const XMLElement* j = s->FirstChildElement("joint"); j; j = j->NextSiblingElement("joint")) {
    const std::string joint = ctx.need(j, "name", el + " <joint>");
    const std::string jel = el + " joint '" + joint + "'";
    const std::string value = ctx.need(j, "value", jel);
    const auto tok = detail::splitBlanks(value);
    if (tok.size() != 1) {
      ctx.fail(ErrorCode::kParseError, jel, "expected one value, got '" + value + "'", j);
    }
    const auto v = detail::parseDouble(tok[0]);
    if (!v) ctx.fail(ErrorCode::kParseError, jel, "'" + value + "' is not a number", j);
    if (!std::isfinite(*v)) ctx.fail(ErrorCode::kInvalidArgument, jel, "value is not finite", j);
    if (!state.jointValues.emplace(joint, *v).second) {
      ctx.fail(ErrorCode::kDuplicateName, jel, "the joint is given twice", j);
    }
  }
  srdf.namedStates.push_back(std::move(state));
}

// Cross-checks of names: groups always, links and joints when a model is given.
void validate(const Ctx& ctx, const Srdf& srdf, const Model* model,
              const std::map<std::string, const XMLElement*>& groupEl,
              const std::vector<const XMLElement*>& stateEl,
              const std::vector<const XMLElement*>& eeEl,
              const std::vector<const XMLElement*>& dcEl,
              const std::vector<const XMLElement*>& passiveEl) {
  auto checkLink = [&](const std::string& link, const std::string& element, const XMLElement* at) {
    if (model && !model->findLink(link)) {
      ctx.fail(ErrorCode::kUnknownLink, element,
               "link '" + link + "' is not in model '" + model->name + "'", at);
    }
  };
  auto checkJoint = [&](const std::string& joint, const std::string& element,
                        const XMLElement* at) {
    if (model && !model->findJoint(joint)) {
      ctx.fail(ErrorCode::kUnknownJoint, element,
               "joint '" + joint + "' is not in model '" + model->name + "'", at);
    }
  };
  auto checkGroup = [&](const std::string& group, const std::string& element,
                        const XMLElement* at) {
    if (!srdf.findGroup(group)) {
      ctx.fail(ErrorCode::kUnknownGroup, element, "group '" + group + "' is not defined", at);
    }
  };

  for (const auto& g : srdf.groups) {
    const XMLElement* at = groupEl.at(g.name);
    const std::string el = quoted("group", g.name);
    for (const auto& j : g.joints)
      checkJoint(j, el + " <joint '" + j + "'>", at);
    for (const auto& l : g.links)
      checkLink(l, el + " <link '" + l + "'>", at);
    for (const auto& [base, tip] : g.chains) {
      const std::string cel = el + " <chain " + base + " -> " + tip + ">";
      checkLink(base, cel, at);
      checkLink(tip, cel, at);
      if (model) {
        // The tip must hang below the base, or the chain has no joints to walk.
        const int b = model->linkIndex(base);
        int l = model->linkIndex(tip);
        while (l != b && model->links[l].parentJoint >= 0) {
          l = model->joints[model->links[l].parentJoint].parentLink;
        }
        if (l != b) {
          ctx.fail(ErrorCode::kInvalidModel, cel,
                   "tip link '" + tip + "' is not below base link '" + base + "'", at);
        }
      }
    }
    for (const auto& s : g.subgroups)
      checkGroup(s, el + " <group '" + s + "'>", at);
  }
  // Subgroup loops would make group resolution recurse forever.
  std::function<void(const std::string&, std::vector<std::string>&)> visit =
      [&](const std::string& name, std::vector<std::string>& path) {
        if (std::find(path.begin(), path.end(), name) != path.end()) {
          ctx.fail(ErrorCode::kInvalidModel, quoted("group", path.front()),
                   "subgroups form a loop through group '" + name + "'", groupEl.at(path.front()));
        }
        path.push_back(name);
        for (const auto& s : srdf.findGroup(name)->subgroups)
          visit(s, path);
        path.pop_back();
      };
  for (const auto& g : srdf.groups) {
    std::vector<std::string> path;
    visit(g.name, path);
  }
  for (std::size_t i = 0; i < srdf.namedStates.size(); ++i) {
    const auto& s = srdf.namedStates[i];
    const std::string el = quoted("group_state", s.name);
    checkGroup(s.group, el, stateEl[i]);
    for (const auto& [j, v] : s.jointValues)
      checkJoint(j, el + " joint '" + j + "'", stateEl[i]);
  }
  for (std::size_t i = 0; i < srdf.endEffectors.size(); ++i) {
    const auto& e = srdf.endEffectors[i];
    const std::string el = quoted("end_effector", e.name);
    checkLink(e.parentLink, el, eeEl[i]);
    checkGroup(e.group, el, eeEl[i]);
    if (!e.parentGroup.empty()) checkGroup(e.parentGroup, el, eeEl[i]);
  }
  for (std::size_t i = 0; i < srdf.disabledCollisions.size(); ++i) {
    const auto& d = srdf.disabledCollisions[i];
    const std::string el = "disable_collisions (" + d.link1 + ", " + d.link2 + ")";
    checkLink(d.link1, el, dcEl[i]);
    checkLink(d.link2, el, dcEl[i]);
  }
  for (std::size_t i = 0; i < srdf.passiveJoints.size(); ++i) {
    checkJoint(srdf.passiveJoints[i], quoted("passive_joint", srdf.passiveJoints[i]), passiveEl[i]);
  }
}

}  // namespace

Srdf loadSrdfString(const std::string& xml, const std::string& sourceName, const Model* model) {
  const Ctx ctx{sourceName.empty() ? std::string("<srdf string>") : sourceName};
  tinyxml2::XMLDocument doc;
  const XMLElement* robot = detail::parseRobotDocument(doc, xml, ctx.source);
  Srdf srdf;
  const char* rn = robot->Attribute("name");
  srdf.robotName = rn ? rn : "";
  std::map<std::string, const XMLElement*> groupEl;
  std::vector<const XMLElement*> stateEl, eeEl, dcEl, passiveEl;
  for (const XMLElement* e = robot->FirstChildElement(); e; e = e->NextSiblingElement()) {
    const std::string tag = e->Name();
    if (tag == "group") {
      const std::size_t before = srdf.passiveJoints.size();
      parseGroup(ctx, e, srdf);
      groupEl[srdf.groups.back().name] = e;
      passiveEl.resize(passiveEl.size() + srdf.passiveJoints.size() - before, e);
    } else if (tag == "group_state") {
      parseState(ctx, e, srdf);
      stateEl.push_back(e);
    } else if (tag == "end_effector") {
      EndEffector ee;
      ee.name = ctx.need(e, "name", "end_effector");
      const std::string el = quoted("end_effector", ee.name);
      ee.parentLink = ctx.need(e, "parent_link", el);
      ee.group = ctx.need(e, "group", el);
      const char* pg = e->Attribute("parent_group");
      ee.parentGroup = pg ? pg : "";
      srdf.endEffectors.push_back(std::move(ee));
      eeEl.push_back(e);
    } else if (tag == "disable_collisions") {
      DisabledCollision d;
      d.link1 = ctx.need(e, "link1", "disable_collisions");
      d.link2 = ctx.need(e, "link2", "disable_collisions (" + d.link1 + ", ?)");
      const char* r = e->Attribute("reason");
      d.reason = r ? r : "";
      srdf.disabledCollisions.push_back(std::move(d));
      dcEl.push_back(e);
    } else if (tag == "passive_joint") {
      srdf.passiveJoints.push_back(ctx.need(e, "name", "passive_joint"));
      passiveEl.push_back(e);
    }
    // virtual_joint, link_sphere_approximation, ...: not needed by fiore.
  }
  validate(ctx, srdf, model, groupEl, stateEl, eeEl, dcEl, passiveEl);
  return srdf;
}

Srdf loadSrdfFile(const std::string& path, const Model* model) {
  const auto bytes = detail::readFileBytes(path);
  if (!bytes) throw Error(ErrorCode::kFileNotFound, path, "", "SRDF file not found or unreadable");
  return loadSrdfString(*bytes, path, model);
}

std::vector<int> groupJointIndices(const Model& model, const Srdf& srdf, const std::string& group) {
  const std::string src =
      model.sourcePath.empty() ? "model '" + model.name + "'" : model.sourcePath;
  if (!srdf.findGroup(group)) {
    throw Error(ErrorCode::kUnknownGroup, src, quoted("group", group),
                "the SRDF defines no such group");
  }
  const std::set<std::string> passive(srdf.passiveJoints.begin(), srdf.passiveJoints.end());
  std::set<int> picked;
  auto add = [&](int j) {
    const Joint& jt = model.joints[j];
    // Only independently commanded joints: mimic followers and passive joints have no q.
    if (jt.qIndex >= 0 && !passive.count(jt.name)) picked.insert(j);
  };
  std::set<std::string> visited;
  std::function<void(const std::string&)> collect = [&](const std::string& name) {
    if (!visited.insert(name).second) return;  // shared or looping subgroups
    const PlanningGroup* g = srdf.findGroup(name);
    if (g == nullptr) {
      throw Error(ErrorCode::kUnknownGroup, src, quoted("group", name),
                  "subgroup of '" + group + "' is not defined");
    }
    const std::string el = quoted("group", name);
    for (const auto& j : g->joints)
      add(model.jointIndex(j));
    for (const auto& l : g->links) {
      const int pj = model.links[model.linkIndex(l)].parentJoint;
      if (pj >= 0) add(pj);
    }
    for (const auto& [base, tip] : g->chains) {
      const int b = model.linkIndex(base);
      int l = model.linkIndex(tip);
      while (l != b) {
        const int pj = model.links[l].parentJoint;
        if (pj < 0) {
          throw Error(ErrorCode::kInvalidModel, src, el + " <chain " + base + " -> " + tip + ">",
                      "tip link is not below base link");
        }
        add(pj);
        l = model.joints[pj].parentLink;
      }
    }
    for (const auto& s : g->subgroups)
      collect(s);
  };
  collect(group);
  // Tree (depth-first) order: root -> tip along chains, and the same as q order.
  std::vector<int> out(picked.begin(), picked.end());
  std::sort(out.begin(), out.end(),
            [&](int a, int b) { return model.joints[a].qIndex < model.joints[b].qIndex; });
  return out;
}

Eigen::VectorXd namedStatePositions(const Model& model, const Srdf& srdf, const std::string& state,
                                    const std::vector<int>& jointIndices) {
  const std::string src =
      model.sourcePath.empty() ? "model '" + model.name + "'" : model.sourcePath;
  const NamedState* first = nullptr;
  // A state name may exist for several groups ("open" for two grippers): take the first one
  // that covers every requested joint.
  for (const auto& s : srdf.namedStates) {
    if (s.name != state) continue;
    if (!first) first = &s;
    bool covers = true;
    for (int j : jointIndices) {
      if (j < 0 || j >= static_cast<int>(model.joints.size())) {
        throw Error(ErrorCode::kInvalidArgument, src, "joint index " + std::to_string(j),
                    "out of range");
      }
      covers = covers && s.jointValues.count(model.joints[j].name) > 0;
    }
    if (covers) {
      Eigen::VectorXd q(static_cast<Eigen::Index>(jointIndices.size()));
      for (std::size_t i = 0; i < jointIndices.size(); ++i) {
        q[static_cast<Eigen::Index>(i)] = s.jointValues.at(model.joints[jointIndices[i]].name);
      }
      return q;
    }
  }
  if (!first) {
    throw Error(ErrorCode::kInvalidArgument, src, quoted("group_state", state),
                "the SRDF defines no such state");
  }
  for (int j : jointIndices) {
    if (!first->jointValues.count(model.joints[j].name)) {
      throw Error(ErrorCode::kInvalidArgument, src, quoted("group_state", state),
                  "gives no value for joint '" + model.joints[j].name + "'");
    }
  }
  throw Error(ErrorCode::kInternal, src, quoted("group_state", state), "unreachable");
}

}  // namespace fiore
