// The Bullet twin: construction from core Models, the fixed step, actuators, flowers, contacts.
#include "twin/twin.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <set>

#include "core/error.hpp"
#include "core/log.hpp"
#include "twin/internal.hpp"

namespace fiore::twin {

const char* toString(FlowerStatus s) {
  switch (s) {
    case FlowerStatus::kAttached: return "attached";
    case FlowerStatus::kFree: return "free";
    case FlowerStatus::kHeld: return "held";
    case FlowerStatus::kInBox: return "in_box";
    case FlowerStatus::kTorn: return "torn";
  }
  return "attached";
}

namespace {

constexpr double kBladeClosed = 0.95;      // rad, blade_joint upper limit in fiore_mm.urdf
constexpr double kBladeEdgeLength = 0.08;  // m, along +z of blade_edge (URDF comment)
constexpr double kGripFriction = 0.8;
constexpr double kJawLossTime = 0.1;    // s without rigid jaw contact: the object has left
constexpr double kJawTouchGap = 0.001;  // m: a contact point this close counts as a touch
// m: a peduncle origin pulled this far off its place on the stem has torn off.
constexpr double kPeduncleYield = 0.003;
// Steps (12.5 ms) the platform must stay deeper than TwinOptions::flowerCrushDepth in a free
// flower to crush it: a flower dropped into the box may dip that deep for a step or two.
constexpr int kCrushDepthSteps = 3;

enum class ObjKind { kRobotLink, kStatic, kLeaf, kFlower };

struct ObjInfo {
  ObjKind kind = ObjKind::kStatic;
  std::string name;
  int robotLink = -1;  // URDF link index (robot)
  int flower = -1;
  bool ground = false;    // the floor the wheels roll on (never a bumper contact)
  bool flexible = false;  // the platform brushes it (leaves, hanging flowers, stubs)
  int stub = -1;          // index into Impl::stubs (a peduncle stub left on the stem)
};

// Rotation of a principal inertia frame with the moments; rejects non-physical inertia.
struct MassProps {
  double mass = 0;
  Vec3 com = Vec3::Zero();
  Mat3 inertia = Mat3::Zero();  // about com, in the reference frame
};

void addLinkMass(MassProps& acc, const Inertial& in, const Pose& X_Ref_Link) {
  const Pose X = X_Ref_Link * in.X_LinkInertia;
  const Mat3 R = X.linear();
  const Mat3 I = R * in.principalMoments.asDiagonal() * R.transpose();
  const Vec3 c = X.translation();
  const double m0 = acc.mass, m1 = in.mass;
  const Vec3 com = (m0 * acc.com + m1 * c) / (m0 + m1);
  auto shift = [](double m, const Vec3& d) {
    return Mat3(m * (d.squaredNorm() * Mat3::Identity() - d * d.transpose()));
  };
  acc.inertia = acc.inertia + shift(m0, acc.com - com) + I + shift(m1, c - com);
  acc.com = com;
  acc.mass = m0 + m1;
}

void clampNorm2(double& x, double& y, double limit) {
  const double n = std::hypot(x, y);
  if (n > limit && n > 0) {
    x *= limit / n;
    y *= limit / n;
  }
}

double clampAbs(double v, double limit) {
  return std::max(-limit, std::min(limit, v));
}

// Velocity towards a position target that can still brake within `acc` (no overshoot).
double approachVelocity(double error, double gain, double vmax, double acc) {
  const double brake = std::sqrt(2.0 * acc * std::abs(error));
  const double v = std::min({vmax, gain * std::abs(error), brake});
  return error >= 0 ? v : -v;
}

// Overlap filter: group/mask, then SRDF-disabled pairs of the robot's own links.
struct FilterCallback : public btOverlapFilterCallback {
  const btMultiBody* robot = nullptr;
  std::vector<std::vector<char>> disabled;  // [bullet link + 1][bullet link + 1]

  bool needBroadphaseCollision(btBroadphaseProxy* a, btBroadphaseProxy* b) const override {
    if (!(a->m_collisionFilterGroup & b->m_collisionFilterMask) ||
        !(b->m_collisionFilterGroup & a->m_collisionFilterMask))
      return false;
    const auto* oa = static_cast<const btCollisionObject*>(a->m_clientObject);
    const auto* ob = static_cast<const btCollisionObject*>(b->m_clientObject);
    const auto* la = btMultiBodyLinkCollider::upcast(oa);
    const auto* lb = btMultiBodyLinkCollider::upcast(ob);
    if (la && lb && la->m_multiBody == robot && lb->m_multiBody == robot)
      return !disabled[la->m_link + 1][lb->m_link + 1];
    return true;
  }
};

struct JointCtl {
  enum class Mode { kPosition, kVelocity, kTrajectory } mode = Mode::kPosition;
  double target = 0;    // position target
  double velocity = 0;  // velocity target (velocity mode)
  double lastCmd = 0;   // last commanded velocity (acceleration limiting)
  double vmax = 1, amax = 3, effort = 10;
  int bt = -1;  // bullet link index
  btMultiBodyJointMotor* motor = nullptr;
  // Position limit: in the solver only while the joint is near one of its ends (updateLimits).
  btMultiBodyJointLimitConstraint* limit = nullptr;
  double lower = 0, upper = 0;
  bool limitInWorld = false;
};

struct Flower {
  const worlds::FlowerTruth* truth = nullptr;
  btRigidBody* body = nullptr;
  btGeneric6DofSpring2Constraint* hinge = nullptr;  // bending spring at the stem (on wake)
  btPoint2PointConstraint* anchor = nullptr;        // the peduncle's origin on the stem (on wake)
  bool dormant = true, wakeRequest = false;
  double mass = 0;
  Vec3 moments = Vec3::Zero();
  btMultiBodyFixedConstraint* grasp = nullptr;
  Pose X_Body_Ped = Pose::Identity();
  Pose X_Ped_Flower = Pose::Identity();
  Pose X_Base_Body = Pose::Identity();  // in the box: rides with the platform
  double restTime = 0;
  bool touchLeft = false, touchRight = false;
  int obj = -1;
  double slipDelay = -1;              // fault: s after the carry starts it slips out (< 0: never)
  double carryStart = -1;             // time the held flower was cut (or grasped free)
  bool slipping = false;              // slipped: passes through the jaws until clear of them
  Vec3 externalForce = Vec3::Zero();  // applyFlowerForce, N, map
  std::vector<int> pedVisuals;        // visual items of the whole peduncle
  btCompoundShape* shape = nullptr;
  bool splittable = false;  // one cylinder along z over [0, L], visual and collision
  // Peduncle load at the stem (hinge reaction): feedback of the last solve and a 50 ms ring of
  // the force (N) and the moment about the peduncle origin (N m), for the break test.
  std::unique_ptr<btJointFeedback> feedback, anchorFeedback;
  std::array<Vec3, 12> loadForce{}, loadTorque{};
  int loadHead = 0, loadCount = 0;
  std::int64_t hingeStep = -1;  // step the hinge was created (no solve yet)
  // Crush (twin/README.md, "Crushed flowers"): consecutive steps the platform penetrated the
  // free flower deeper than TwinOptions::flowerCrushDepth; set when it is to be crushed after
  // the contact pass (the world is not modified inside it).
  int deepSteps = 0;
  std::int64_t deepStep = -2;  // the last step counted in deepSteps
  bool crushRequest = false;
};

struct Obstacle {
  std::string name;
  std::unique_ptr<btBoxShape> shape;
  std::unique_ptr<btCollisionObject> object;
  int visual = -1;
};

}  // namespace

struct Twin::Impl {
  TwinOptions opt;
  const robots::RobotDescription& robot;
  const worlds::LoadedWorld& world;
  Noise noise;

  // Bullet world (declaration order = construction order; destroyed in reverse).
  std::unique_ptr<btDefaultCollisionConfiguration> config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btMultiBodyConstraintSolver> solver;
  std::unique_ptr<btMultiBodyDynamicsWorld> dw;
  FilterCallback filter;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btTriangleMesh>> triMeshes;
  std::vector<std::unique_ptr<btCollisionObject>> statics;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<btMultiBodyConstraint>> mbConstraints;
  std::vector<std::unique_ptr<btRigidBody>> bodies;
  std::vector<std::unique_ptr<btTypedConstraint>> constraints;
  std::unique_ptr<btMultiBody> mb;
  btAlignedObjectArray<btQuaternion> scratchQ;
  btAlignedObjectArray<btVector3> scratchV;

  std::vector<ObjInfo> objects;
  std::vector<btCollisionObject*> modelStatics;  // construction scratch: one plant's statics

  // Robot mapping.
  std::vector<int> btIndex;      // URDF link -> bullet link (-1 = base)
  std::vector<Pose> X_Com_Link;  // URDF link in its Bullet link's centre-of-mass frame
  Pose X_RootLink_BaseCom = Pose::Identity();
  std::array<JointCtl, 6> arm;
  JointCtl fingerL, fingerR, blade;
  int linkTool0 = -1, linkFingerL = -1, linkFingerR = -1, linkBladeEdge = -1, linkColor = -1,
      linkDepth = -1, linkArm6 = -1;
  int objFingerL = -1, objFingerR = -1;

  // Trajectory.
  std::vector<int> trajJoints;                   // arm index per trajectory column
  std::vector<JointTrajectoryPoint> trajPoints;  // with an implicit start point
  std::vector<std::vector<double>> trajVel;      // velocities used for interpolation
  double trajStart = 0;
  bool trajActive = false;

  // Gripper / cutter.
  double gripTarget = 0.04, gripForce = 20.0;
  double stallTime = 0, openingRate = 0;
  // Holding latches once the jaws stall closing on an object and stays set while they stay
  // stalled on it: jitter of the jaws during a fast carry does not clear it; an opening
  // command, the jaws losing their object (no rigid contact for kJawLossTime) or reaching the
  // commanded opening (nothing left between them) does.
  bool holding = false;
  bool jawTouchL = false, jawTouchR = false;  // rigid contact this step (recordContacts)
  double jawLossTime = 0;
  int held = -1;
  bool bladeCmdClosed = false;
  bool cutAttempt = false;
  CutEvent attempt;
  std::vector<CutEvent> cuts;

  // Base.
  robots::WheelSpeeds wheelCmd{0, 0, 0, 0};
  robots::BaseTwist twistRef, twistTrue;
  Pose2D pose, odomPose;
  Twist2D odomTwist;
  std::array<double, 4> encPos{0, 0, 0, 0}, encVel{0, 0, 0, 0};
  Pose X_Map_Base = Pose::Identity();

  // Battery.
  double soc = 1.0, powerW = 0.0;
  bool charging = false;

  // Flowers and contacts.
  std::vector<Flower> flowers;
  std::vector<FlowerState> flowerStates;
  std::vector<ContactRecord> contacts;
  std::vector<std::pair<int, int>> contactKeys;
  int inBox = 0;

  std::vector<VisualItem> visuals;
  std::uint64_t visualsRev = 0;
  std::deque<Geometry> extraGeometry;  // runtime visuals (obstacles, split peduncles)
  std::vector<std::unique_ptr<btCollisionObject>> stubs;  // peduncle stubs on the stems
  std::vector<int> stubVisuals;                           // parallel to stubs
  std::vector<int> stubBreaks;  // stubs to bend off after the contact pass (recordContacts)
  bool crushPending = false;    // some Flower::crushRequest is set

  TwinFaults faults;
  bool cutFault = false;  // the current cut attempt is to fail
  std::vector<Obstacle> obstacles;
  Vec4 obstacleRgba = Vec4(0.80, 0.45, 0.15, 1.0);
  bool bumped = false;
  // The largest force (this step's impulse / dt) an arm link's contact with rigid structure
  // carried in the last contact pass: above the wheels' tractive limit the drives stall.
  double armSnagForce = 0;
  // The drives stalled on an arm snag; the arm stays pressed where the platform pushed it
  // until it is free of rigid structure (its contacts read at most the tractive limit).
  bool tractionStall = false;
  double baseDepth = 0;  // rigid penetration of the platform at its current pose
  bool refreshed = false;
  double t = 0;
  std::int64_t steps = 0;

  Impl(const robots::RobotDescription& r, const worlds::LoadedWorld& w, const TwinOptions& o)
      : opt(o), robot(r), world(w), noise(o.seed) {}

  ~Impl() {
    if (!dw) return;
    for (auto& c : constraints)
      dw->removeConstraint(c.get());
    for (auto& c : mbConstraints)
      dw->removeMultiBodyConstraint(c.get());
    for (auto& f : flowers)
      if (f.grasp) dw->removeMultiBodyConstraint(f.grasp);
    for (auto& b : bodies)
      dw->removeRigidBody(b.get());
    for (auto& s : statics)
      dw->removeCollisionObject(s.get());
    for (auto& s : stubs)
      dw->removeCollisionObject(s.get());
    for (auto& o : obstacles)
      dw->removeCollisionObject(o.object.get());
    if (mb) dw->removeMultiBody(mb.get());
    for (auto& c : colliders)
      dw->removeCollisionObject(c.get());
    for (auto& f : flowers)
      delete f.grasp;
  }

  int addObj(ObjKind k, std::string name, int robotLink = -1, int flower = -1) {
    objects.push_back({k, std::move(name), robotLink, flower});
    return static_cast<int>(objects.size()) - 1;
  }

  // ------------------------------------------------------------ shapes
  btCollisionShape* own(btCollisionShape* s) {
    s->setMargin(btScalar(opt.collisionMargin));
    shapes.emplace_back(s);
    return s;
  }

  btCollisionShape* makeShape(const Shape& sh, bool moving, const std::string& where) {
    switch (sh.type) {
      case ShapeType::kBox: return own(new btBoxShape(toBt(Vec3(sh.size / 2))));
      case ShapeType::kCylinder:
        return own(new btCylinderShapeZ(
            btVector3(btScalar(sh.radius), btScalar(sh.radius), btScalar(sh.length / 2))));
      case ShapeType::kSphere: return own(new btSphereShape(btScalar(sh.radius)));
      case ShapeType::kCapsule:
        return own(new btCapsuleShapeZ(btScalar(sh.radius), btScalar(sh.length)));
      case ShapeType::kMesh: {
        if (!sh.mesh)
          throw Error(ErrorCode::kInvalidModel, where, sh.meshPath,
                      "mesh not loaded (load models with loadMeshes = true)");
        if (moving) {
          // Moving concave meshes are unsupported in Bullet: use the convex hull.
          auto* hull = new btConvexHullShape();
          for (const auto& v : sh.mesh->vertices)
            hull->addPoint(toBt(Vec3(v)), false);
          hull->recalcLocalAabb();
          return own(hull);
        }
        auto tm = std::make_unique<btTriangleMesh>();
        for (const auto& tri : sh.mesh->triangles)
          tm->addTriangle(toBt(Vec3(sh.mesh->vertices[tri[0]])),
                          toBt(Vec3(sh.mesh->vertices[tri[1]])),
                          toBt(Vec3(sh.mesh->vertices[tri[2]])));
        auto* bvh = new btBvhTriangleMeshShape(tm.get(), true);
        triMeshes.push_back(std::move(tm));
        return own(bvh);
      }
    }
    throw Error(ErrorCode::kInternal, where, "shape", "unknown shape type");
  }

  // Compound of geometries, each placed at X_Frame_Geom.
  btCompoundShape* compound(const std::vector<std::pair<const Geometry*, Pose>>& geoms, bool moving,
                            const std::string& where) {
    auto* c = new btCompoundShape(true, static_cast<int>(geoms.size()));
    own(c);
    for (const auto& [g, X] : geoms)
      c->addChildShape(toBt(X), makeShape(g->shape, moving, where));
    return c;
  }

  Vec4 colourOf(const Model& m, const Geometry& g) const {
    if (g.rgba) return *g.rgba;
    auto it = m.materials.find(g.materialName);
    if (it != m.materials.end()) return it->second.rgba;
    return Vec4(0.7, 0.7, 0.7, 1.0);
  }

  // ------------------------------------------------------------ construction
  void build() {
    if (!(opt.timeStep > 0 && opt.timeStep <= 0.02) || opt.solverIterations < 1 ||
        !(opt.collisionMargin >= 0 && opt.collisionMargin < 0.05) ||
        !(opt.base.wheelSlip >= 0 && opt.base.wheelSlip <= 0.5) || opt.base.wheelNoise < 0 ||
        opt.base.encoderNoise < 0 || !(opt.base.tractionCoefficient > 0) || opt.laser.beams < 1 ||
        opt.laser.beams > 10000 || !(opt.battery.capacityWh > 0) ||
        !(opt.contactErp > 0 && opt.contactErp <= 1))
      throw Error(ErrorCode::kInvalidArgument, "twin options", "",
                  "time step in (0, 0.02], >= 1 solver iteration, margin in [0, 0.05), slip in "
                  "[0, 0.5], non-negative noise, positive traction coefficient, 1-10000 laser "
                  "beams, positive capacity, contact ERP in (0, 1]");
    if (!(opt.peduncleBreakForce > 0) || !(opt.peduncleBreakTorque > 0) ||
        !(opt.peduncleBendStiffness > 0 && std::isfinite(opt.peduncleBendStiffness)))
      throw Error(ErrorCode::kInvalidArgument, "twin options", "peduncle",
                  "break force and moment must be positive (infinity: never tears) and the "
                  "bending stiffness positive and finite, got " +
                      std::to_string(opt.peduncleBreakForce) + " N, " +
                      std::to_string(opt.peduncleBreakTorque) + " N m, " +
                      std::to_string(opt.peduncleBendStiffness) + " N m/rad");
    if (!(opt.flowerCrushForce > 0) || !(opt.flowerCrushDepth > 0))
      throw Error(ErrorCode::kInvalidArgument, "twin options", "flower crush",
                  "crush force and depth must be positive (infinity: never crushed), got " +
                      std::to_string(opt.flowerCrushForce) + " N, " +
                      std::to_string(opt.flowerCrushDepth) + " m");
    soc = std::clamp(opt.battery.initialStateOfCharge, 0.0, 1.0);
    config = std::make_unique<btDefaultCollisionConfiguration>();
    dispatcher = std::make_unique<btCollisionDispatcher>(config.get());
    broadphase = std::make_unique<btDbvtBroadphase>();
    solver = std::make_unique<btMultiBodyConstraintSolver>();
    dw = std::make_unique<btMultiBodyDynamicsWorld>(dispatcher.get(), broadphase.get(),
                                                    solver.get(), config.get());
    dw->setGravity(btVector3(0, 0, btScalar(-opt.gravity)));
    dw->getSolverInfo().m_numIterations = opt.solverIterations;
    // Stop iterating once converged (most steps): 50 is the budget, not the rule. A squared
    // residual of 1e-6 (N s)^2 saves 5 % of a step against 1e-7 with every twin test unchanged.
    dw->getSolverInfo().m_leastSquaresResidualThreshold = 1e-6f;
    // Contact position correction (Baumgarte, split impulse off): Bullet's 0.2 left the jaws
    // 1.5-2 mm inside a held peduncle at 15 N; 0.5 leaves about 0.4 mm.
    dw->getSolverInfo().m_erp2 = btScalar(opt.contactErp);
    // Sleeping and static objects keep their AABBs.
    dw->setForceUpdateAllAabbs(false);
    // One penetration-recovery scheme (Baumgarte) for rigid and multibody contacts alike.
    dw->getSolverInfo().m_splitImpulse = false;
    dw->getPairCache()->setOverlapFilterCallback(&filter);
    buildRobot();
    laserFromModel();
    buildWorld();
    placeBase();
    refreshFlowerStates();
  }

  void buildRobot() {
    const Model& M = robot.model;
    const std::string src = M.sourcePath.empty() ? M.name : M.sourcePath;
    for (std::size_t l = 0; l < M.links.size(); ++l) {
      const auto& in = M.links[l].inertial;
      if (!in) {
        if (static_cast<int>(l) == M.rootLink) continue;
        throw Error(ErrorCode::kMissingInertial, src, "link '" + M.links[l].name + "'",
                    "the twin needs an inertial for every moving link");
      }
      if (!(in->mass > 0) || !(in->principalMoments.minCoeff() > 0))
        throw Error(ErrorCode::kInvalidInertial, src, "link '" + M.links[l].name + "'",
                    "mass and principal moments must be positive");
    }
    for (int j : M.topologicalJoints()) {
      const Joint& J = M.joints[j];
      if (J.mimicJoint)
        throw Error(ErrorCode::kInvalidModel, src, "joint '" + J.name + "'",
                    "mimic joints are not supported by the twin");
      if (J.type == JointType::kFloating || J.type == JointType::kPlanar)
        throw Error(ErrorCode::kInvalidModel, src, "joint '" + J.name + "'",
                    "floating and planar joints are not supported by the twin");
    }

    // Links joined by fixed joints (and the kinematic wheels) merge into one Bullet link: the
    // frames tool0, optical frames, blade_edge carry 1 g placeholders that would only stiffen
    // the articulated-body solve, and every extra link costs per solver row.
    auto isWheel = [&](const Joint& J) {
      return std::find(robot.wheelJointNames.begin(), robot.wheelJointNames.end(), J.name) !=
             robot.wheelJointNames.end();
    };
    auto movable = [&](const Joint& J) {
      return !isWheel(J) && (J.type == JointType::kRevolute || J.type == JointType::kContinuous ||
                             J.type == JointType::kPrismatic);
    };
    const std::size_t nl = M.links.size();
    std::vector<int> groupRoot(nl, M.rootLink);
    std::vector<Pose> X_Root_Link(nl, Pose::Identity());
    std::vector<int> rootJoints;  // movable joints, topological order
    for (int j : M.topologicalJoints()) {
      const Joint& J = M.joints[j];
      if (movable(J)) {
        groupRoot[J.childLink] = J.childLink;
        rootJoints.push_back(j);
      } else {
        groupRoot[J.childLink] = groupRoot[J.parentLink];
        X_Root_Link[J.childLink] = X_Root_Link[J.parentLink] * J.X_ParentJoint;
      }
    }
    // Mass properties per group, in the group root's frame, then its principal frame.
    std::map<int, MassProps> props;
    for (std::size_t l = 0; l < nl; ++l)
      if (M.links[l].inertial)
        addLinkMass(props[groupRoot[l]], *M.links[l].inertial, X_Root_Link[l]);
    std::map<int, Pose> X_Root_Inertia;
    std::map<int, Vec3> moments;
    for (auto& [g, mp] : props) {
      Eigen::SelfAdjointEigenSolver<Mat3> eig(mp.inertia);
      Mat3 R = eig.eigenvectors();
      if (R.determinant() < 0) R.col(2) = -R.col(2);
      Pose X = Pose::Identity();
      X.linear() = R;
      X.translation() = mp.com;
      X_Root_Inertia[g] = X;
      moments[g] = eig.eigenvalues().cwiseMax(1e-9);
    }
    if (!props.count(M.rootLink)) {
      props[M.rootLink].mass = 1.0;
      X_Root_Inertia[M.rootLink] = Pose::Identity();
      moments[M.rootLink] = Vec3::Constant(0.1);
    }
    std::map<int, int> btOfGroup{{M.rootLink, -1}};
    int n = 0;
    for (int j : rootJoints)
      btOfGroup[M.joints[j].childLink] = n++;
    btIndex.assign(nl, -2);
    X_Com_Link.assign(nl, Pose::Identity());
    for (std::size_t l = 0; l < nl; ++l) {
      btIndex[l] = btOfGroup[groupRoot[l]];
      X_Com_Link[l] = X_Root_Inertia[groupRoot[l]].inverse() * X_Root_Link[l];
    }
    X_RootLink_BaseCom = X_Root_Inertia[M.rootLink];

    // Links downstream of arm_joint_1 move with the arm; the rest is the platform.
    const int armRootJoint = robot.armJointIndices[0];
    std::vector<char> onArm(nl, 0);
    for (int j : M.topologicalJoints()) {
      const Joint& J = M.joints[j];
      onArm[J.childLink] = (j == armRootJoint) || onArm[J.parentLink];
    }

    mb = std::make_unique<btMultiBody>(n, btScalar(props[M.rootLink].mass),
                                       toBt(moments[M.rootLink]), true, false);
    for (int j : rootJoints) {
      const Joint& J = M.joints[j];
      const int c = J.childLink, gp = groupRoot[J.parentLink];
      const int i = btOfGroup[c], parent = btOfGroup[gp];
      const Pose X_Ip_J =
          X_Root_Inertia[gp].inverse() * X_Root_Link[J.parentLink] * J.X_ParentJoint;
      const Pose X_Ic_C = X_Root_Inertia[c].inverse();
      const Quat rot(X_Ic_C.linear() * X_Ip_J.linear().transpose());
      const btVector3 toPivot = toBt(Vec3(X_Ip_J.translation()));
      const btVector3 toCom = toBt(Vec3(-X_Ic_C.translation()));
      const btVector3 axis = toBt(Vec3(X_Ic_C.linear() * J.axis));
      const btScalar mass = btScalar(props[c].mass);
      const btVector3 mom = toBt(moments[c]);
      if (J.type == JointType::kPrismatic)
        mb->setupPrismatic(i, mass, mom, parent, toBt(rot), axis, toPivot, toCom, true);
      else
        mb->setupRevolute(i, mass, mom, parent, toBt(rot), axis, toPivot, toCom, true);
    }
    mb->setHasSelfCollision(true);
    mb->setCanSleep(false);
    mb->finalizeMultiDof();
    dw->addMultiBody(mb.get());

    // SRDF collision filter, in place before any collider enters the broadphase.
    filter.robot = mb.get();
    // Two merged groups skip each other only if the SRDF disables every pair of their links
    // that carry collision geometry.
    filter.disabled.assign(n + 1, std::vector<char>(n + 1, 0));
    {
      std::set<std::pair<int, int>> off;
      for (const auto& d : robot.srdf.disabledCollisions) {
        const auto a = M.findLink(d.link1), b = M.findLink(d.link2);
        if (!a || !b) continue;  // the SRDF loader has validated names already
        off.insert({*a, *b});
        off.insert({*b, *a});
      }
      std::vector<std::vector<int>> members(n + 1);
      for (std::size_t l = 0; l < nl; ++l)
        if (!M.links[l].collisions.empty()) members[btIndex[l] + 1].push_back(static_cast<int>(l));
      for (int ga = 0; ga <= n; ++ga)
        for (int gb = 0; gb <= n; ++gb) {
          if (ga == gb || members[ga].empty() || members[gb].empty()) continue;
          bool all = true;
          for (int la : members[ga])
            for (int lb : members[gb])
              all = all && off.count({la, lb});
          filter.disabled[ga][gb] = all;
        }
    }

    // Colliders: one compound per Bullet link, children in its centre-of-mass frame, named
    // after the group's root link (e.g. camera contacts report arm_link_6).
    std::map<int, std::vector<std::pair<const Geometry*, Pose>>> geoms;
    for (std::size_t l = 0; l < nl; ++l)
      for (const auto& c : M.links[l].collisions)
        geoms[groupRoot[l]].emplace_back(&c, X_Com_Link[l] * c.X_LinkGeom);
    for (auto& [g, list] : geoms) {
      const Link& L = M.links[g];
      auto* shape = compound(list, true, src);
      auto col = std::make_unique<btMultiBodyLinkCollider>(mb.get(), btOfGroup[g]);
      col->setCollisionShape(shape);
      col->setFriction(0.8);
      const int obj = addObj(ObjKind::kRobotLink, L.name, g);
      col->setUserIndex(obj);
      int group = onArm[g] ? kGroupArm : kGroupBase;
      int mask = 0;
      if (L.name == "blade") group = kGroupBlade;
      if (group == kGroupArm)
        mask = kGroupStatic | kGroupLeaf | kGroupArm | kGroupBase | kGroupFlowerAttached |
               kGroupFlowerFree;
      else if (group == kGroupBase)
        mask = kGroupArm | kGroupFlowerFree;  // kinematic: no contacts with static structure
      else
        mask = kGroupStatic | kGroupLeaf | kGroupBase;
      dw->addCollisionObject(col.get(), group, mask);
      if (btOfGroup[g] < 0)
        mb->setBaseCollider(col.get());
      else
        mb->getLink(btOfGroup[g]).m_collider = col.get();
      if (L.name == "finger_left") objFingerL = obj;
      if (L.name == "finger_right") objFingerR = obj;
      colliders.push_back(std::move(col));
    }

    // Joint limits and motors.
    auto setupCtl = [&](JointCtl& c, const std::string& name) {
      const int j = M.jointIndex(name);
      const Joint& J = M.joints[j];
      c.bt = btIndex[J.childLink];
      c.vmax = J.limits.velocity > 0 ? J.limits.velocity : 1.0;
      c.amax = J.limits.acceleration > 0 ? J.limits.acceleration : 4.0 * c.vmax;
      c.effort = J.limits.effort > 0 ? J.limits.effort : 10.0;
      if (J.limits.hasPosition) {
        auto lim = std::make_unique<btMultiBodyJointLimitConstraint>(
            mb.get(), c.bt, btScalar(J.limits.lower), btScalar(J.limits.upper));
        dw->addMultiBodyConstraint(lim.get());
        c.limit = lim.get();
        c.lower = J.limits.lower;
        c.upper = J.limits.upper;
        c.limitInWorld = true;
        mbConstraints.push_back(std::move(lim));
      }
      auto motor = std::make_unique<btMultiBodyJointMotor>(mb.get(), c.bt, btScalar(0),
                                                           btScalar(c.effort * opt.timeStep));
      c.motor = motor.get();
      dw->addMultiBodyConstraint(motor.get());
      mbConstraints.push_back(std::move(motor));
    };
    for (int k = 0; k < 6; ++k)
      setupCtl(arm[k], robot.armJointNames[k]);
    setupCtl(fingerL, "finger_left_joint");
    setupCtl(fingerR, "finger_right_joint");
    setupCtl(blade, "blade_joint");
    linkTool0 = M.linkIndex("tool0");
    linkFingerL = M.linkIndex("finger_left");
    linkFingerR = M.linkIndex("finger_right");
    linkBladeEdge = M.linkIndex("blade_edge");
    linkColor = M.linkIndex(robot.camera.color.frame);
    linkDepth = M.linkIndex(robot.camera.depth.frame);
    linkArm6 = M.linkIndex("arm_link_6");
    findJawBoxes();

    // Start: home pose if the SRDF has it, jaws open, blade open.
    robots::Joints6 q0 = robots::Joints6::Zero();
    if (const NamedState* s = robot.srdf.findState("home", "arm"))
      for (int k = 0; k < 6; ++k) {
        auto it = s->jointValues.find(robot.armJointNames[k]);
        if (it != s->jointValues.end()) q0[k] = it->second;
      }
    setArm(q0);
    setJoint(fingerL, 0.02);
    setJoint(fingerR, 0.02);
    setJoint(blade, 0.0);

    for (std::size_t l = 0; l < M.links.size(); ++l)
      for (const auto& v : M.links[l].visuals)
        visuals.push_back(
            {&v, colourOf(M, v), "fiore_mm/" + M.links[l].name, static_cast<int>(l), v.X_LinkGeom});
  }

  // The scanner's mounting: the model's laser_link (relative to the root link) unless the
  // options name a pose other than LaserOptions' default.
  void laserFromModel() {
    const Model& M = robot.model;
    const auto l = M.findLink("laser_link");
    const bool isDefault =
        (opt.laser.X_Base_Laser.matrix() - LaserOptions{}.X_Base_Laser.matrix()).norm() == 0.0;
    if (l && isDefault) {
      const auto X = linkPoses(M, Eigen::VectorXd::Zero(M.nq()), Pose::Identity());
      opt.laser.X_Base_Laser = X[static_cast<std::size_t>(M.rootLink)].inverse() * X[*l];
    }
    if (!opt.laser.X_Base_Laser.matrix().allFinite())
      throw Error(ErrorCode::kInvalidArgument, "twin options", "laser.X_Base_Laser",
                  "must be finite");
  }

  // Motor effort of the last step (0 before the first: Bullet sizes its arrays on first use).
  double effort(const JointCtl& c) const {
    return steps > 0 ? c.motor->getAppliedImpulse(0) / opt.timeStep : 0.0;
  }

  void setJoint(JointCtl& c, double q) {
    mb->setJointPos(c.bt, btScalar(q));
    mb->setJointVel(c.bt, 0);
    c.target = q;
    c.lastCmd = 0;
    c.mode = JointCtl::Mode::kPosition;
  }

  void setArm(const robots::Joints6& q) {
    for (int k = 0; k < 6; ++k)
      setJoint(arm[k], q[k]);
    trajActive = false;
  }

  void buildWorld() {
    const int robotLinks = static_cast<int>(robot.model.links.size());
    const int staticAnchor = robotLinks;
    // Flower and peduncle links are handled as bodies; index them first.
    std::map<std::string, const worlds::FlowerTruth*> flowerLink, pedLink;
    if (opt.loadFlowers)
      for (const auto& f : world.data.truth.flowers) {
        flowerLink[f.model + "/" + f.link] = &f;
        pedLink[f.model + "/" + f.peduncleLink] = &f;
      }
    std::map<const worlds::FlowerTruth*, int> flowerOf;
    for (std::size_t mi = 0; mi < world.models.size(); ++mi) {
      const Model& M = world.models[mi];
      const worlds::ModelEntry& E = world.data.models[mi];
      const std::string src = world.directory + "/" + E.urdf;
      const bool isGreenhouse = E.name == "greenhouse";
      if (isGreenhouse) {
        auto it = M.materials.find("obstacle");
        if (it != M.materials.end()) obstacleRgba = it->second.rgba;
      }
      const std::vector<Pose> X = linkPoses(M, Eigen::VectorXd::Zero(M.nq()), E.X_MapModel);
      modelStatics.clear();
      for (std::size_t l = 0; l < M.links.size(); ++l) {
        const Link& L = M.links[l];
        const std::string key = E.name + "/" + L.name;
        if (flowerLink.count(key) || pedLink.count(key)) continue;
        const std::string inst = isGreenhouse ? "greenhouse/" + L.name : L.name;
        for (const auto& v : L.visuals)
          visuals.push_back({&v, colourOf(M, v), inst, staticAnchor, X[l] * v.X_LinkGeom});
        if (L.collisions.empty()) continue;
        std::vector<std::pair<const Geometry*, Pose>> g;
        for (const auto& c : L.collisions)
          g.emplace_back(&c, c.X_LinkGeom);
        btCollisionShape* shape = compound(g, false, src);
        btTransform X_Map_Shape = toBt(X[l]);
        if (isGreenhouse && L.name == "floor") {
          // The floor's top face as a half-space: a free flower pressed into the floor (e.g.
          // under the chassis) is always pushed up, never through a thin slab and out below.
          btVector3 lo, hi;
          shape->getAabb(X_Map_Shape, lo, hi);
          shape = own(new btStaticPlaneShape(btVector3(0, 0, 1), hi.z()));
          X_Map_Shape.setIdentity();
        }
        auto obj = std::make_unique<btCollisionObject>();
        obj->setCollisionShape(shape);
        obj->setWorldTransform(X_Map_Shape);
        obj->setFriction(0.8);
        const bool leaf = L.name.size() > 7 && L.name.compare(L.name.size() - 7, 7, "_leaves") == 0;
        const int oi = addObj(leaf ? ObjKind::kLeaf : ObjKind::kStatic, inst);
        objects[oi].ground = isGreenhouse && L.name == "floor";
        objects[oi].flexible = leaf;
        obj->setUserIndex(oi);
        if (leaf)
          obj->setCollisionFlags(obj->getCollisionFlags() |
                                 btCollisionObject::CF_NO_CONTACT_RESPONSE);
        obj->setCollisionFlags(obj->getCollisionFlags() | btCollisionObject::CF_STATIC_OBJECT);
        // Inactive: its AABB is never recomputed (it never moves); pairs with active bodies
        // are still tested.
        obj->setActivationState(ISLAND_SLEEPING);
        dw->addCollisionObject(
            obj.get(), leaf ? kGroupLeaf : kGroupStatic,
            leaf ? kGroupArm | kGroupBlade : kGroupArm | kGroupBlade | kGroupFlowerFree);
        modelStatics.push_back(obj.get());
        statics.push_back(std::move(obj));
      }
      if (!opt.loadFlowers) continue;
      for (const auto& ft : world.data.truth.flowers) {
        if (ft.model != E.name) continue;
        const auto fl = M.findLink(ft.link), pl = M.findLink(ft.peduncleLink);
        if (!fl || !pl)
          throw Error(ErrorCode::kUnknownLink, src, "flower '" + ft.id + "'",
                      "ground truth names links the plant model does not have");
        buildFlower(M, ft, X[*pl], X[*fl], src);
      }
    }
  }

  void buildFlower(const Model& M, const worlds::FlowerTruth& ft, const Pose& X_Map_Ped,
                   const Pose& X_Map_Fl, const std::string& src) {
    const Link& P = M.links[M.linkIndex(ft.peduncleLink)];
    const Link& F = M.links[M.linkIndex(ft.link)];
    if (!P.inertial || !F.inertial)
      throw Error(ErrorCode::kMissingInertial, src, "flower '" + ft.id + "'",
                  "peduncle and flower links need inertials to fall");
    const Pose X_Ped_Fl = X_Map_Ped.inverse() * X_Map_Fl;
    MassProps mp;
    addLinkMass(mp, *P.inertial, Pose::Identity());
    addLinkMass(mp, *F.inertial, X_Ped_Fl);
    Eigen::SelfAdjointEigenSolver<Mat3> eig(mp.inertia);
    Mat3 R = eig.eigenvectors();
    if (R.determinant() < 0) R.col(2) = -R.col(2);
    Pose X_Ped_Body = Pose::Identity();
    X_Ped_Body.linear() = R;
    X_Ped_Body.translation() = mp.com;
    const Pose X_Body_Ped = X_Ped_Body.inverse();
    std::vector<std::pair<const Geometry*, Pose>> g;
    for (const auto& c : P.collisions)
      g.emplace_back(&c, X_Body_Ped * c.X_LinkGeom);
    for (const auto& c : F.collisions)
      g.emplace_back(&c, X_Body_Ped * X_Ped_Fl * c.X_LinkGeom);
    auto* shape = compound(g, true, src);
    Vec3 moments = eig.eigenvalues().cwiseMax(1e-9);
    // Dormant until touched or cut: a static body (mass 0) costs nothing per step; wake()
    // gives it its mass and hangs it on its stem.
    btRigidBody::btRigidBodyConstructionInfo ci(0, nullptr, shape, btVector3(0, 0, 0));
    ci.m_startWorldTransform = toBt(X_Map_Ped * X_Ped_Body);
    ci.m_friction = 0.9;
    ci.m_linearDamping = 0.0;   // free fall stays ballistic (drop test)
    ci.m_angularDamping = 0.3;  // air drag on petals
    // Soft petals and a ribbed fruit do not roll like a rigid cylinder: without rolling
    // resistance a flower lying in the box rocks on its convex hull for seconds.
    ci.m_rollingFriction = 0.01;
    ci.m_spinningFriction = 0.01;
    auto body = std::make_unique<btRigidBody>(ci);
    // Dormant, it only detects: the arm's first touch wakes it (after the step) instead of
    // striking an immovable body for one step (an impulse of the arm's whole momentum).
    body->setCollisionFlags(body->getCollisionFlags() | btCollisionObject::CF_NO_CONTACT_RESPONSE);
    const int fi = static_cast<int>(flowers.size());
    Flower f;
    f.truth = &ft;
    f.body = body.get();
    f.X_Body_Ped = X_Body_Ped;
    f.X_Ped_Flower = X_Ped_Fl;
    f.mass = mp.mass;
    f.moments = moments;
    f.obj = addObj(ObjKind::kFlower, ft.id, -1, fi);
    objects[f.obj].flexible = true;
    f.shape = static_cast<btCompoundShape*>(shape);
    body->setUserIndex(f.obj);
    // A freed flower slides off its own stem without a start-up kick from the stem it grew on.
    for (btCollisionObject* o : modelStatics)
      body->setIgnoreCollisionCheck(o, true);
    dw->addRigidBody(body.get(), kGroupFlowerAttached, kGroupArm);
    const int anchor = static_cast<int>(robot.model.links.size()) + 1 + fi;
    for (const auto& v : P.visuals) {
      f.pedVisuals.push_back(static_cast<int>(visuals.size()));
      visuals.push_back({&v, colourOf(M, v), ft.peduncleLink, anchor, v.X_LinkGeom});
    }
    for (const auto& v : F.visuals)
      visuals.push_back({&v, colourOf(M, v), ft.id, anchor, X_Ped_Fl * v.X_LinkGeom});
    auto isPedCylinder = [&](const Geometry& geo) {
      return geo.shape.type == ShapeType::kCylinder &&
             (geo.X_LinkGeom.linear() - Mat3::Identity()).norm() < 1e-9 &&
             (geo.X_LinkGeom.translation() - Vec3(0, 0, 0.5 * geo.shape.length)).norm() < 1e-6 &&
             std::abs(geo.shape.length - ft.peduncleLength) < 1e-5;
    };
    f.splittable = P.visuals.size() == 1 && P.collisions.size() == 1 &&
                   isPedCylinder(P.visuals[0]) && isPedCylinder(P.collisions[0]);
    FlowerState st;
    st.id = ft.id;
    st.peduncleLength = ft.peduncleLength;
    st.peduncleRadius = ft.peduncleRadius;
    flowerStates.push_back(st);
    flowers.push_back(std::move(f));
    bodies.push_back(std::move(body));
  }

  // A dormant flower becomes dynamic, hanging from the stem at the peduncle origin: locked
  // translation, springy bending (gravity off: the stiff peduncle carries the bloom). The
  // joint itself never breaks in Bullet: stepPeduncles() tears it from its measured load.
  void wake(int i) {
    Flower& f = flowers[i];
    if (!f.dormant) return;
    f.dormant = false;
    dw->removeRigidBody(f.body);
    f.body->setCollisionFlags(
        f.body->getCollisionFlags() &
        ~(btCollisionObject::CF_STATIC_OBJECT | btCollisionObject::CF_NO_CONTACT_RESPONSE));
    f.body->setMassProps(btScalar(f.mass), toBt(f.moments));
    f.body->updateInertiaTensor();
    f.body->setFlags(f.body->getFlags() | BT_DISABLE_WORLD_GRAVITY);
    dw->addRigidBody(f.body, kGroupFlowerAttached, kGroupArm);
    f.body->setGravity(btVector3(0, 0, 0));
    auto hinge = std::make_unique<btGeneric6DofSpring2Constraint>(*f.body, toBt(f.X_Body_Ped));
    // Translation: a point joint at the peduncle's origin whose impulse per axis is clamped to
    // the break force (a peduncle cannot carry more than its strength, so no single rigid
    // step transmits an arm's whole push); the bending spring below carries no force.
    hinge->setLinearLowerLimit(btVector3(1, 1, 1));  // lower > upper: free
    hinge->setLinearUpperLimit(btVector3(-1, -1, -1));
    // Limits well beyond the bend at which the spring alone carries the break moment: a pressed
    // flower tears while its bending is elastic, not on a rigid stop (which would take an
    // impact's whole momentum in one step).
    const btScalar lim =
        btScalar(std::clamp(1.5 * opt.peduncleBreakTorque / opt.peduncleBendStiffness, 0.6, 1.2));
    hinge->setAngularLowerLimit(btVector3(-lim, -lim, -lim));
    hinge->setAngularUpperLimit(btVector3(lim, lim, lim));
    // Damping about 0.7 of critical for the bloom's inertia about the stem.
    const Vec3 cp = f.X_Body_Ped.inverse().translation();  // centre of mass, peduncle frame
    const double inertiaAtStem = f.moments.maxCoeff() + f.mass * cp.squaredNorm();
    const double damping = 1.4 * std::sqrt(opt.peduncleBendStiffness * inertiaAtStem);
    for (int k = 3; k < 6; ++k) {
      hinge->enableSpring(k, true);
      hinge->setStiffness(k, btScalar(opt.peduncleBendStiffness), false);
      hinge->setDamping(k, btScalar(damping), false);
    }
    hinge->setEquilibriumPoint();
    if (!f.feedback) f.feedback = std::make_unique<btJointFeedback>();
    if (!f.anchorFeedback) f.anchorFeedback = std::make_unique<btJointFeedback>();
    *f.feedback = btJointFeedback();
    *f.anchorFeedback = btJointFeedback();
    hinge->setJointFeedback(f.feedback.get());
    auto anchor =
        std::make_unique<btPoint2PointConstraint>(*f.body, toBt(Vec3(f.X_Body_Ped.translation())));
    anchor->m_setting.m_impulseClamp = std::isfinite(opt.peduncleBreakForce)
                                           ? btScalar(opt.peduncleBreakForce * opt.timeStep)
                                           : btScalar(0);  // 0: unclamped
    anchor->setJointFeedback(f.anchorFeedback.get());
    f.loadHead = f.loadCount = 0;
    f.hingeStep = steps;
    dw->addConstraint(hinge.get(), true);
    dw->addConstraint(anchor.get(), true);
    f.hinge = hinge.get();
    f.anchor = anchor.get();
    constraints.push_back(std::move(hinge));
    constraints.push_back(std::move(anchor));
    f.body->activate(true);
  }

  // ------------------------------------------------------------ poses
  void placeBase() {
    X_Map_Base = Pose::Identity();
    X_Map_Base.translation() = Vec3(pose.x, pose.y, 0.0);
    X_Map_Base.linear() = Eigen::AngleAxisd(pose.yaw, Vec3::UnitZ()).toRotationMatrix();
    mb->setBaseWorldTransform(toBt(X_Map_Base * X_RootLink_BaseCom));
    mb->forwardKinematics(scratchQ, scratchV);
    mb->updateCollisionObjectWorldTransforms(scratchQ, scratchV);
  }

  Pose linkPose(int l) const {
    const int i = btIndex[l];
    const btTransform T =
        i < 0 ? mb->getBaseWorldTransform() : mb->getLink(i).m_cachedWorldTransform;
    return fromBt(T) * X_Com_Link[l];
  }

  Pose flowerBodyPose(const Flower& f) const {
    if (flowerStates[&f - flowers.data()].status == FlowerStatus::kInBox)
      return X_Map_Base * f.X_Base_Body;
    return fromBt(f.body->getWorldTransform());
  }

  void refreshFlowerStates() {
    for (std::size_t i = 0; i < flowers.size(); ++i) {
      if (flowers[i].dormant && refreshed) continue;  // static until woken
      const Pose X_Map_Ped = flowerBodyPose(flowers[i]) * flowers[i].X_Body_Ped;
      flowerStates[i].X_Map_Peduncle = X_Map_Ped;
      flowerStates[i].X_Map_Flower = X_Map_Ped * flowers[i].X_Ped_Flower;
    }
    refreshed = true;
  }

  // ------------------------------------------------------------ the step
  // N, what the wheels can push with before they slip (BaseOptions::tractionCoefficient).
  double tractionLimit() const {
    return opt.base.tractionCoefficient * mb->getBaseMass() * opt.gravity;
  }

  void stepBase() {
    const double dt = opt.timeStep;
    const auto& lim = robot.base;
    const auto& mp = robot.mecanum;
    robots::BaseTwist cmd = robots::mecanumForward(mp, wheelCmd);
    clampNorm2(cmd.vx, cmd.vy, lim.maxSpeed);
    cmd.wz = clampAbs(cmd.wz, lim.maxYawRate);
    double dvx = cmd.vx - twistRef.vx, dvy = cmd.vy - twistRef.vy;
    clampNorm2(dvx, dvy, lim.maxAcceleration * dt);
    twistRef.vx += dvx;
    twistRef.vy += dvy;
    twistRef.wz += clampAbs(cmd.wz - twistRef.wz, lim.maxYawAcceleration * dt);
    const robots::WheelSpeeds w = robots::mecanumInverse(mp, twistRef);
    robots::WheelSpeeds ground{}, measured{};
    for (int k = 0; k < 4; ++k) {
      ground[k] = w[k] * (1.0 - opt.base.wheelSlip);
      if (opt.base.wheelNoise > 0) ground[k] += opt.base.wheelNoise * noise.gaussian();
      measured[k] = w[k];
      if (opt.base.encoderNoise > 0) measured[k] += opt.base.encoderNoise * noise.gaussian();
    }
    const robots::BaseTwist moved = robots::mecanumForward(mp, ground);
    Pose2D next = pose;
    integrate(next, moved, dt);
    const bool moving = next.x != pose.x || next.y != pose.y || next.yaw != pose.yaw;
    const bool snagged = armSnagForce > tractionLimit();
    if (armSnagForce == 0) tractionStall = false;
    if (moving && snagged) tractionStall = true;
    if (moving && (snagged || bumperBlocks(next, std::hypot(moved.vx, moved.vy)))) {
      // Bumper: the drives stop where the platform touches rigid geometry; traction: the
      // wheels slip where an arm link wedged in rigid structure holds the platform back.
      bumped = true;
      twistRef = {};
      twistTrue = {};
      odomTwist = {};
      encVel = {0, 0, 0, 0};
      placeBaseFast();
      return;
    }
    if (moving) bumped = false;
    for (int k = 0; k < 4; ++k) {
      encVel[k] = measured[k];
      encPos[k] += measured[k] * dt;
    }
    twistTrue = moved;
    const robots::BaseTwist odo = robots::mecanumForward(mp, measured);
    odomTwist = {odo.vx, odo.vy, odo.wz};
    pose = next;
    integrate(odomPose, odo, dt);
    placeBaseFast();
  }

  static Pose baseTransform(const Pose2D& p) {
    Pose X = Pose::Identity();
    X.translation() = Vec3(p.x, p.y, 0.0);
    X.linear() = Eigen::AngleAxisd(p.yaw, Vec3::UnitZ()).toRotationMatrix();
    return X;
  }

  // Penetrations of the platform's collider placed at X_Map_Base with the world: per object,
  // the deepest point. Rigid objects block, flexible ones (leaves, hanging flowers) are
  // brushed; the floor never counts.
  struct BaseHit {
    int obj;
    double depth;
  };
  std::vector<BaseHit> baseHits;

  double platformOverlap(const Pose& X_Map_Base_) {
    baseHits.clear();
    btMultiBodyLinkCollider* col = mb->getBaseCollider();
    if (!col) return 0.0;
    const btTransform saved = col->getWorldTransform();
    col->setWorldTransform(toBt(X_Map_Base_ * X_RootLink_BaseCom));
    struct Cb : btCollisionWorld::ContactResultCallback {
      const Impl* impl = nullptr;
      const btCollisionObject* self = nullptr;
      std::vector<BaseHit>* hits = nullptr;
      bool needsCollision(btBroadphaseProxy* p) const override {
        if (!(p->m_collisionFilterGroup & (kGroupStatic | kGroupLeaf | kGroupFlowerAttached)))
          return false;
        const int u = static_cast<const btCollisionObject*>(p->m_clientObject)->getUserIndex();
        return u >= 0 && !impl->objects[u].ground;
      }
      btScalar addSingleResult(btManifoldPoint& cp, const btCollisionObjectWrapper* a, int, int,
                               const btCollisionObjectWrapper* b, int, int) override {
        const double depth = -cp.getDistance();
        if (depth <= 0) return 0;
        const btCollisionObject* o =
            a->getCollisionObject() == self ? b->getCollisionObject() : a->getCollisionObject();
        const int u = o->getUserIndex();
        for (auto& h : *hits)
          if (h.obj == u) {
            h.depth = std::max(h.depth, depth);
            return 0;
          }
        hits->push_back({u, depth});
        return 0;
      }
    } cb;
    cb.impl = this;
    cb.self = col;
    cb.hits = &baseHits;
    dw->contactTest(col, cb);
    col->setWorldTransform(saved);
    double rigid = 0;
    for (const auto& h : baseHits)
      if (!objects[h.obj].flexible) rigid = std::max(rigid, h.depth);
    return rigid;
  }

  // True when moving to `next` pushes the platform deeper into rigid geometry than it is now
  // (a teleport into a wall may still back out). Records the platform's contacts.
  bool bumperBlocks(const Pose2D& next, double speed) {
    const double depth = platformOverlap(baseTransform(next));
    const bool block = depth > baseDepth + 1e-7;
    const double bumperForce = mb->getBaseMass() * speed / 0.1;  // stops within 0.1 s
    const int baseObj = mb->getBaseCollider()->getUserIndex();
    for (const auto& h : baseHits) {
      const ObjInfo& o = objects[h.obj];
      if (!o.flexible && !block) continue;  // grazing contact it may slide along: none yet
      const double force = o.kind == ObjKind::kLeaf ? opt.leafStiffness * h.depth
                           : o.flexible             ? 0.0
                                                    : bumperForce;
      noteContact(baseObj, h.obj, force, h.depth);
    }
    if (!block) baseDepth = depth;
    return block;
  }

  std::size_t contactRecord(int a, int b) {
    std::size_t r = 0;
    while (r < contactKeys.size() && contactKeys[r] != std::make_pair(a, b))
      ++r;
    if (r == contactKeys.size()) {
      contactKeys.emplace_back(a, b);
      const bool self = objects[b].kind == ObjKind::kRobotLink;
      contacts.push_back({objects[a].name, self ? "fiore_mm/" + objects[b].name : objects[b].name,
                          t, t, 0.0, 0.0, 0, 0.0});
      impulseWindows.emplace_back();
    }
    return r;
  }

  void noteContact(int a, int b, double force, double depth) {
    ContactRecord& rec = contacts[contactRecord(a, b)];
    rec.lastTime = t;
    rec.force = force;
    rec.maxForce = std::max(rec.maxForce, force);
    rec.maxPenetration = std::max(rec.maxPenetration, depth);
    ++rec.steps;
  }

  // Per contact record: the impulses of the last kForceWindow steps (ring), for the mean force.
  struct ImpulseWindow {
    std::array<double, 12> ring{};  // 12 steps = 50 ms at 1/240 s
    std::int64_t lastStep = -1000;
    int head = 0;
  };
  std::vector<ImpulseWindow> impulseWindows;  // parallel to contacts

  // A rigid contact's impulse this step: the record's force is the mean over the window.
  void noteImpulse(int a, int b, double impulse, double depth) {
    noteContact(a, b, windowMean(contactRecord(a, b), impulse), depth);
  }

  // Enters this step's impulse of record r into its window; the mean force over the window.
  double windowMean(std::size_t r, double impulse) {
    ImpulseWindow& w = impulseWindows[r];
    const int n = static_cast<int>(w.ring.size());
    // Steps without contact since the last note count as zero impulse.
    const std::int64_t gap = std::min<std::int64_t>(steps - w.lastStep, n);
    for (std::int64_t k = 1; k < gap; ++k) {
      w.head = (w.head + 1) % n;
      w.ring[static_cast<std::size_t>(w.head)] = 0.0;
    }
    w.head = (w.head + 1) % n;
    w.ring[static_cast<std::size_t>(w.head)] = impulse;
    w.lastStep = steps;
    double sum = 0;
    for (double v : w.ring)
      sum += v;
    return sum / (n * opt.timeStep);
  }

  // Exact SE(2) motion under a constant body twist for dt.
  static void integrate(Pose2D& p, const robots::BaseTwist& tw, double dt) {
    const double th = tw.wz * dt;
    double ax, ay;  // body-frame displacement
    if (std::abs(th) < 1e-9) {
      ax = tw.vx * dt;
      ay = tw.vy * dt;
    } else {
      const double s = std::sin(th) / tw.wz, c = (1.0 - std::cos(th)) / tw.wz;
      ax = s * tw.vx - c * tw.vy;
      ay = c * tw.vx + s * tw.vy;
    }
    const double cy = std::cos(p.yaw), sy = std::sin(p.yaw);
    p.x += cy * ax - sy * ay;
    p.y += sy * ax + cy * ay;
    p.yaw = std::remainder(p.yaw + th, 2.0 * M_PI);
  }

  void placeBaseFast() {
    X_Map_Base.translation() = Vec3(pose.x, pose.y, 0.0);
    X_Map_Base.linear() = Eigen::AngleAxisd(pose.yaw, Vec3::UnitZ()).toRotationMatrix();
    mb->setBaseWorldTransform(toBt(X_Map_Base * X_RootLink_BaseCom));
  }

  void drive(JointCtl& c, double vcmd, double maxForce) {
    const double dt = opt.timeStep;
    vcmd = clampAbs(vcmd, c.vmax);
    vcmd = c.lastCmd + clampAbs(vcmd - c.lastCmd, c.amax * dt);
    c.lastCmd = vcmd;
    c.motor->setVelocityTarget(btScalar(vcmd), 1.0f);
    c.motor->setMaxAppliedImpulse(btScalar(maxForce * dt));
  }

  void sampleTrajectory(double tt, int col, double& q, double& v) const {
    const auto& P = trajPoints;
    if (tt <= P.front().timeFromStart) {
      q = P.front().positions[col];
      v = 0;
      return;
    }
    if (tt >= P.back().timeFromStart) {
      q = P.back().positions[col];
      v = 0;
      return;
    }
    std::size_t k = 0;
    while (k + 2 < P.size() && P[k + 1].timeFromStart <= tt)
      ++k;
    const double t0 = P[k].timeFromStart, t1 = P[k + 1].timeFromStart, h = t1 - t0;
    const double s = (tt - t0) / h;
    const double p0 = P[k].positions[col], p1 = P[k + 1].positions[col];
    const double m0 = trajVel[k][col] * h, m1 = trajVel[k + 1][col] * h;
    // Cubic Hermite.
    const double s2 = s * s, s3 = s2 * s;
    q = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1 +
        (s3 - s2) * m1;
    v = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * m0 + (-6 * s2 + 6 * s) * p1 +
         (3 * s2 - 2 * s) * m1) /
        h;
  }

  void stepArm() {
    const double K = opt.armPositionGain;
    if (trajActive && t - trajStart > trajPoints.back().timeFromStart) {
      trajActive = false;
      for (std::size_t c = 0; c < trajJoints.size(); ++c) {
        JointCtl& j = arm[trajJoints[c]];
        j.mode = JointCtl::Mode::kPosition;
        j.target = trajPoints.back().positions[c];
      }
    }
    if (trajActive)
      for (std::size_t c = 0; c < trajJoints.size(); ++c) {
        double qd, vd;
        sampleTrajectory(t - trajStart, static_cast<int>(c), qd, vd);
        JointCtl& j = arm[trajJoints[c]];
        const double q = mb->getJointPos(j.bt);
        j.target = qd;
        // Feed-forward plus a position loop; limits at 110 % leave room to catch up.
        const double v = clampAbs(vd + K * (qd - q), 1.1 * j.vmax);
        const double save = j.vmax, savea = j.amax;
        j.vmax *= 1.1;
        j.amax *= 1.5;
        drive(j, v, j.effort);
        j.vmax = save;
        j.amax = savea;
      }
    for (auto& j : arm) {
      if (j.mode == JointCtl::Mode::kTrajectory) continue;
      const double q = mb->getJointPos(j.bt);
      const double v = j.mode == JointCtl::Mode::kVelocity
                           ? j.velocity
                           : approachVelocity(j.target - q, K, j.vmax, j.amax);
      drive(j, v, j.effort);
    }
    // Fingers: a parallel gripper's jaws are linked (one drive, symmetric stroke): a common
    // closing speed from the opening error plus a stiff centring term; force limited.
    const double qT = std::clamp(gripTarget / 2.0, 0.0, 0.02);
    const double fmax = std::min(gripForce, fingerL.effort);
    const double qL = mb->getJointPos(fingerL.bt), qR = mb->getJointPos(fingerR.bt);
    // Holding a flower, the drive stops closing and holds (still up to its force): the contacts'
    // position correction then lifts the jaws back to the peduncle's surface instead of
    // fighting a motor that keeps squeezing into it (which left 1.5-2 mm penetration a side).
    const double vClose =
        held >= 0 && holding && gripTarget < qL + qR
            ? 0.0
            : approachVelocity(qT - 0.5 * (qL + qR), 20.0, fingerL.vmax, fingerL.amax);
    const double centre = 40.0 * 0.5 * (qR - qL);
    drive(fingerL, vClose + centre, fmax);
    drive(fingerR, vClose - centre, fmax);
    const double bq = mb->getJointPos(blade.bt);
    drive(
        blade,
        approachVelocity((bladeCmdClosed ? kBladeClosed : 0.0) - bq, 30.0, blade.vmax, blade.amax),
        blade.effort);
  }

  // A joint's limit constraint takes two solver rows (each an articulated-body pass to set up
  // and one per iteration) every step it is in the world, so it is there only while the joint
  // is within reach of an end (0.02 rad or m plus four steps at its speed) and could cross it:
  // not while it rests there held by its motor (its targets never lie beyond an end), unless
  // the motor is saturated (something pushes the joint; the limit is back the next step).
  void updateLimits() {
    auto update = [&](JointCtl& c) {
      if (!c.limit) return;
      const double q = mb->getJointPos(c.bt), v = std::abs(mb->getJointVel(c.bt));
      const double reach = 0.02 + 4.0 * v * opt.timeStep;
      const bool saturated = steps == 0 || std::abs(c.motor->getAppliedImpulse(0)) >=
                                               0.95 * c.motor->getMaxAppliedImpulse();
      const bool resting = v < 1e-3 && !saturated;
      const bool near = (q - c.lower < reach || c.upper - q < reach) && !resting;
      if (near && !c.limitInWorld) dw->addMultiBodyConstraint(c.limit);
      if (!near && c.limitInWorld) dw->removeMultiBodyConstraint(c.limit);
      c.limitInWorld = near;
    };
    for (auto& j : arm)
      update(j);
    update(fingerL);
    update(fingerR);
    update(blade);
  }

  void stepGripperLogic() {
    const double dt = opt.timeStep;
    const double qL = mb->getJointPos(fingerL.bt), qR = mb->getJointPos(fingerR.bt);
    const double vL = mb->getJointVel(fingerL.bt), vR = mb->getJointVel(fingerR.bt);
    const double opening = qL + qR;
    const bool closing = gripTarget < opening - 0.001;
    // The opening's speed, low-passed over ~50 ms: contacts on a springy peduncle jitter.
    openingRate += (vL + vR - openingRate) * std::min(1.0, dt / 0.05);
    const bool stalled = std::abs(openingRate) < 0.01 && opening > 0.001;
    if (!holding) {
      stallTime = closing && stalled ? stallTime + dt : 0.0;
      holding = stallTime > 0.05;
      jawLossTime = 0;
    } else {
      // A held flower counts as in the jaws while its peduncle passes between them (its contacts
      // come and go: the cut lets it settle a fraction of a millimetre off the pads).
      const bool inJaws = jawTouchL || jawTouchR || (held >= 0 && peduncleInJaws(held));
      jawLossTime = inJaws ? 0.0 : jawLossTime + dt;
      const bool openCommand = gripTarget > opening + 0.001;
      const bool reachedTarget = opening <= gripTarget + 0.0005;  // e.g. closed fully
      if (openCommand || reachedTarget || jawLossTime > kJawLossTime) {
        holding = false;
        stallTime = 0;
      }
    }
    if (held >= 0 && !holding) release();  // opened, or the object left the jaws
    if (held < 0 && holding) {
      for (std::size_t i = 0; i < flowers.size(); ++i) {
        Flower& f = flowers[i];
        const auto st = flowerStates[i].status;
        if (!(f.touchLeft && f.touchRight)) continue;
        if (st != FlowerStatus::kAttached && st != FlowerStatus::kFree) continue;
        grasp(static_cast<int>(i));
        break;
      }
    }
    if (held >= 0 && flowers[held].slipDelay >= 0 && flowers[held].carryStart >= 0 &&
        flowerStates[held].status == FlowerStatus::kHeld &&
        t >= flowers[held].carryStart + flowers[held].slipDelay)
      slip();
    if (held >= 0 && flowers[held].grasp)
      flowers[held].grasp->setMaxAppliedImpulse(
          btScalar(2.0 * kGripFriction * std::min(gripForce, fingerL.effort) * dt));
  }

  // The jaws' collision boxes (finger link frames) for peduncleInJaws(); empty when a finger
  // has no box collision (then only contacts tell).
  std::vector<std::pair<int, std::pair<Pose, Vec3>>> jawBoxes;  // link, (X_Link_Box, half size)

  void findJawBoxes() {
    for (int l : {linkFingerL, linkFingerR})
      for (const auto& c : robot.model.links[static_cast<std::size_t>(l)].collisions)
        if (c.shape.type == ShapeType::kBox)
          jawBoxes.push_back({l, {c.X_LinkGeom, c.shape.size / 2}});
  }

  // True when the part of flower i's peduncle that rides with it (above the cut) passes within
  // its radius + 2 mm of the region spanned by the jaws (the box around both jaw pads, in
  // tool0 coordinates): it is still between them.
  bool peduncleInJaws(int i) const {
    if (jawBoxes.empty()) return false;
    const Pose X_Tool_Map = linkPose(linkTool0).inverse();
    Vec3 lo = Vec3::Constant(1e9), hi = -lo;
    for (const auto& [l, box] : jawBoxes) {
      const Pose X = X_Tool_Map * linkPose(l) * box.first;
      for (int k = 0; k < 8; ++k) {
        const Vec3 corner((k & 1) ? box.second.x() : -box.second.x(),
                          (k & 2) ? box.second.y() : -box.second.y(),
                          (k & 4) ? box.second.z() : -box.second.z());
        lo = lo.cwiseMin(X * corner);
        hi = hi.cwiseMax(X * corner);
      }
    }
    const FlowerState& st = flowerStates[static_cast<std::size_t>(i)];
    const double grow = st.peduncleRadius + 0.002;
    lo.array() -= grow;
    hi.array() += grow;
    const Pose X = X_Tool_Map * st.X_Map_Peduncle;
    const Vec3 p0 = X * Vec3(0, 0, st.cutAt), p1 = X * Vec3(0, 0, st.peduncleLength);
    // Segment against the box, slab by slab (Liang-Barsky).
    double s0 = 0, s1 = 1;
    const Vec3 d = p1 - p0;
    for (int a = 0; a < 3; ++a) {
      if (std::abs(d[a]) < 1e-12) {
        if (p0[a] < lo[a] || p0[a] > hi[a]) return false;
        continue;
      }
      double u = (lo[a] - p0[a]) / d[a], v = (hi[a] - p0[a]) / d[a];
      if (u > v) std::swap(u, v);
      s0 = std::max(s0, u);
      s1 = std::min(s1, v);
      if (s0 > s1) return false;
    }
    return true;
  }

  void grasp(int i) {
    wake(i);
    Flower& f = flowers[i];
    const int l6 = btIndex[linkArm6];
    const btTransform A = mb->getLink(l6).m_cachedWorldTransform;
    const btTransform B = f.body->getWorldTransform();
    const btTransform AB = A.inverse() * B;
    f.grasp =
        new btMultiBodyFixedConstraint(mb.get(), l6, f.body, AB.getOrigin(), btVector3(0, 0, 0),
                                       AB.getBasis(), btMatrix3x3::getIdentity());
    dw->addMultiBodyConstraint(f.grasp);
    f.body->activate(true);
    held = i;
    f.carryStart = -1;
    if (flowerStates[i].status == FlowerStatus::kFree) {
      flowerStates[i].status = FlowerStatus::kHeld;
      f.carryStart = t;
    }
    f.slipDelay = -1;
    if (faults.graspSlipProbability > 0 && noise.uniform01() < faults.graspSlipProbability)
      f.slipDelay = 0.2 + 1.3 * noise.uniform01();
  }

  // Fault: the held flower slips out of the jaws. It passes through them (no contacts with
  // the arm) until it is clear, then collides with everything again.
  void slip() {
    const int i = held;
    release();
    Flower& f = flowers[i];
    f.slipping = true;
    f.slipDelay = -1;
    dw->removeRigidBody(f.body);
    dw->addRigidBody(f.body, kGroupFlowerFree, freeFlowerMask(i) & ~kGroupArm);
    f.body->activate(true);
    log::debug("twin: flower slipped out of the gripper " + flowerStates[i].id);
  }

  void release() {
    Flower& f = flowers[held];
    if (f.grasp) {
      dw->removeMultiBodyConstraint(f.grasp);
      delete f.grasp;
      f.grasp = nullptr;
    }
    if (flowerStates[held].status == FlowerStatus::kHeld)
      flowerStates[held].status = FlowerStatus::kFree;
    f.body->activate(true);
    held = -1;
  }

  static Pose alongZ(double z) {
    Pose X = Pose::Identity();
    X.translation() = Vec3(0, 0, z);
    return X;
  }

  // The cut splits the peduncle at cutAt (m from its origin): the stub stays on the stem (a
  // static body the arm can touch, drawn), the part above rides with the flower.
  void splitPeduncle(int i, double cutAt) {
    Flower& f = flowers[i];
    FlowerState& st = flowerStates[i];
    const double L = st.peduncleLength, r = st.peduncleRadius;
    if (!f.splittable || st.cutAt > 0 || !(cutAt > 0.002 && cutAt < L - 0.002)) return;
    st.cutAt = cutAt;
    const Pose X_Map_Ped = st.X_Map_Peduncle;
    const int staticAnchor = static_cast<int>(robot.model.links.size());
    const int anchor = staticAnchor + 1 + i;
    const VisualItem whole = visuals[static_cast<std::size_t>(f.pedVisuals.front())];
    for (int v : f.pedVisuals)
      visuals[static_cast<std::size_t>(v)].visible = false;
    auto cylinder = [&](double len) -> const Geometry* {
      Geometry g;
      g.name = st.id + (len < cutAt + 1e-12 ? "_stub" : "_peduncle_cut");
      g.shape.type = ShapeType::kCylinder;
      g.shape.radius = r;
      g.shape.length = len;
      extraGeometry.push_back(g);
      return &extraGeometry.back();
    };
    const int stubVisual = static_cast<int>(visuals.size());
    visuals.push_back(
        {cylinder(cutAt), whole.rgba, whole.instance, staticAnchor, X_Map_Ped * alongZ(cutAt / 2)});
    visuals.push_back(
        {cylinder(L - cutAt), whole.rgba, whole.instance, anchor, alongZ(0.5 * (cutAt + L))});
    ++visualsRev;
    // Physics: child 0 of the body's compound is the peduncle (added first in buildFlower). A
    // new compound replaces the old one: editing a compound in place left Bullet's cached
    // contact algorithms of the held flower blind (no jaw contacts until it was let go).
    auto* cutShape = new btCompoundShape(true, f.shape->getNumChildShapes());
    own(cutShape);
    for (int c = 1; c < f.shape->getNumChildShapes(); ++c)
      cutShape->addChildShape(f.shape->getChildTransform(c), f.shape->getChildShape(c));
    cutShape->addChildShape(
        toBt(f.X_Body_Ped * alongZ(0.5 * (cutAt + L))),
        own(new btCylinderShapeZ(btVector3(btScalar(r), btScalar(r), btScalar((L - cutAt) / 2)))));
    if (btBroadphaseProxy* proxy = f.body->getBroadphaseHandle())
      dw->getBroadphase()->getOverlappingPairCache()->cleanProxyFromPairs(proxy, dispatcher.get());
    f.body->setCollisionShape(cutShape);
    f.shape = cutShape;
    if (f.body->getBroadphaseHandle()) dw->updateSingleAabb(f.body);
    auto stub = std::make_unique<btCollisionObject>();
    stub->setCollisionShape(
        own(new btCylinderShapeZ(btVector3(btScalar(r), btScalar(r), btScalar(cutAt / 2)))));
    stub->setWorldTransform(toBt(X_Map_Ped * alongZ(cutAt / 2)));
    stub->setCollisionFlags(stub->getCollisionFlags() | btCollisionObject::CF_STATIC_OBJECT);
    stub->setActivationState(ISLAND_SLEEPING);
    const int oi = addObj(ObjKind::kStatic, st.id + "_stub");
    objects[oi].flexible = true;
    objects[oi].stub = static_cast<int>(stubs.size());
    stub->setUserIndex(oi);
    dw->addCollisionObject(stub.get(), kGroupFlowerAttached, kGroupArm);
    stubs.push_back(std::move(stub));
    stubVisuals.push_back(stubVisual);
  }

  // Into the box as if harvested before: cut at the ground-truth cut point, laid in the next
  // free slot (lanes across the box, layers upwards), riding with the platform.
  void restoreInBox(int i) {
    FlowerState& st = flowerStates[i];
    if (st.status == FlowerStatus::kInBox) return;
    if (held == i) release();
    Flower& f = flowers[i];
    if (st.status == FlowerStatus::kAttached) {
      const auto& T = *f.truth;
      splitPeduncle(i, (T.cutPoint - T.peduncleStart).dot(T.peduncleAxis));
    }
    st.cut = true;
    if (f.hinge && f.hinge->isEnabled()) f.hinge->setEnabled(false);
    if (f.anchor && f.anchor->isEnabled()) f.anchor->setEnabled(false);
    dw->removeRigidBody(f.body);
    f.dormant = false;
    f.slipping = false;
    const Vec3 lo = robot.collectionBoxInsideMin, hi = robot.collectionBoxInsideMax;
    const Vec3 size = hi - lo;
    const int lengthAxis = size.x() >= size.y() ? 0 : 1, across = 1 - lengthAxis;
    constexpr int kLanes = 4;
    const int lane = inBox % kLanes, layer = inBox / kLanes;
    Vec3 slot = 0.5 * (lo + hi);
    slot[across] = lo[across] + (lane + 0.5) * size[across] / kLanes;
    slot.z() = std::min(hi.z() - 0.01, lo.z() + 0.02 + 0.03 * layer);
    Mat3 R = Mat3::Identity();  // peduncle z along the box's length, lying flat
    R.col(2) = Vec3::Unit(lengthAxis);
    R.col(0) = Vec3::UnitZ();
    R.col(1) = R.col(2).cross(R.col(0));
    Pose X_Base_Ped = Pose::Identity();
    X_Base_Ped.linear() = R;
    f.X_Base_Body = X_Base_Ped * f.X_Body_Ped.inverse();
    f.X_Base_Body.translation() = slot;
    st.status = FlowerStatus::kInBox;
    ++inBox;
    const Pose X_Map_Ped = X_Map_Base * f.X_Base_Body * f.X_Body_Ped;
    st.X_Map_Peduncle = X_Map_Ped;
    st.X_Map_Flower = X_Map_Ped * f.X_Ped_Flower;
  }

  // What a free (cut, torn, knocked-off) flower collides with: everything but the attached
  // flowers and leaves; a crushed one no longer with the robot.
  int freeFlowerMask(int i) const {
    const int all = kGroupStatic | kGroupArm | kGroupBase | kGroupFlowerFree;
    return flowerStates[static_cast<std::size_t>(i)].crushed ? all & ~(kGroupBase | kGroupArm)
                                                             : all;
  }

  void freeFlower(int i, FlowerStatus status) {
    wake(i);
    Flower& f = flowers[i];
    if (f.hinge && f.hinge->isEnabled()) f.hinge->setEnabled(false);
    if (f.anchor && f.anchor->isEnabled()) f.anchor->setEnabled(false);
    dw->removeRigidBody(f.body);
    f.body->setFlags(f.body->getFlags() & ~BT_DISABLE_WORLD_GRAVITY);
    dw->addRigidBody(f.body, kGroupFlowerFree, freeFlowerMask(i));
    f.body->setGravity(dw->getGravity());
    f.body->activate(true);
    flowerStates[i].status = held == i ? FlowerStatus::kHeld : status;
  }

  // The peduncles' loads at the stem from the hinges' reactions; above the break force or
  // moment (means over 50 ms) the flower tears off. The feedback holds the joint's force F on
  // the flower and its torque about the flower's centre of mass c; the moment the
  // peduncle carries at its origin p is then M = tau_c - (p - c) x F.
  void stepPeduncles() {
    for (std::size_t i = 0; i < flowers.size(); ++i) {
      Flower& f = flowers[i];
      FlowerState& st = flowerStates[i];
      if (st.status != FlowerStatus::kAttached || !f.hinge || !f.hinge->isEnabled() || !f.feedback)
        continue;
      if (f.hingeStep >= steps) continue;  // created after this step's solve
      // The one-body constructors make the flower body B of the spring and body A of the
      // point joint (the other one is Bullet's fixed body).
      const Vec3 F =
          fromBt(f.feedback->m_appliedForceBodyB + f.anchorFeedback->m_appliedForceBodyA);
      const Vec3 tauC =
          fromBt(f.feedback->m_appliedTorqueBodyB + f.anchorFeedback->m_appliedTorqueBodyA);
      *f.feedback = btJointFeedback();  // the solver adds to it
      *f.anchorFeedback = btJointFeedback();
      const Vec3 p = st.X_Map_Peduncle.translation();
      const Vec3 c = fromBt(f.body->getCenterOfMassPosition());
      const Vec3 M = tauC - (p - c).cross(F);
      const int n = static_cast<int>(f.loadForce.size());
      f.loadHead = (f.loadHead + 1) % n;
      f.loadForce[static_cast<std::size_t>(f.loadHead)] = F;
      f.loadTorque[static_cast<std::size_t>(f.loadHead)] = M;
      f.loadCount = std::min(f.loadCount + 1, n);
      Vec3 sf = Vec3::Zero(), sm = Vec3::Zero();
      for (int k = 0; k < f.loadCount; ++k) {
        sf += f.loadForce[static_cast<std::size_t>(k)];
        sm += f.loadTorque[static_cast<std::size_t>(k)];
      }
      // Over the whole window (steps before the hinge existed carried nothing).
      st.peduncleForce = sf.norm() / n;
      st.peduncleTorque = sm.norm() / n;
      st.maxPeduncleForce = std::max(st.maxPeduncleForce, st.peduncleForce);
      st.maxPeduncleTorque = std::max(st.maxPeduncleTorque, st.peduncleTorque);
      // Yielding: with the point joint's impulse at its clamp the stem lets go of the peduncle
      // (the load reaches the break force within the window, or the origin is pulled away).
      const Vec3 origin =
          fromBt(f.body->getWorldTransform() * toBt(Vec3(f.X_Body_Ped.translation())));
      const double drift = (origin - fromBt(f.anchor->getPivotInB())).norm();
      const bool yielded = std::isfinite(opt.peduncleBreakForce) && drift > kPeduncleYield;
      if (st.peduncleForce >= opt.peduncleBreakForce ||
          st.peduncleTorque > opt.peduncleBreakTorque || yielded)
        tear(static_cast<int>(i));
    }
  }

  void tear(int i) {
    FlowerState& st = flowerStates[static_cast<std::size_t>(i)];
    st.torn = true;
    st.tornAt = t;
    log::debug("twin: flower torn off " + st.id + " (peduncle " + std::to_string(st.peduncleForce) +
               " N, " + std::to_string(st.peduncleTorque) + " N m)");
    freeFlower(i, FlowerStatus::kTorn);
    if (held == i) flowers[static_cast<std::size_t>(i)].carryStart = t;  // torn off in the jaws
    st.peduncleForce = st.peduncleTorque = 0;
  }

  void stepCutter() {
    const double bq = mb->getJointPos(blade.bt), bv = mb->getJointVel(blade.bt);
    if (bladeCmdClosed && !cutAttempt && bq < kBladeClosed - 0.05) {
      cutAttempt = true;
      attempt = CutEvent{};
      attempt.time = t;
      attempt.clearance = 1e9;
      cutFault =
          faults.cutFailureProbability > 0 && noise.uniform01() < faults.cutFailureProbability;
    }
    if (!cutAttempt) return;
    if (bv > 0.05) {
      const Pose E = linkPose(linkBladeEdge);
      const Vec3 e0 = E.translation(), e1 = e0 + kBladeEdgeLength * E.linear().col(2);
      const Vec3 tool = linkPose(linkTool0).translation();
      for (std::size_t i = 0; i < flowers.size(); ++i) {
        if (flowerStates[i].status != FlowerStatus::kAttached) continue;
        const Pose& Pd = flowerStates[i].X_Map_Peduncle;
        const Vec3 p0 = Pd.translation();
        if ((p0 - tool).squaredNorm() > 0.35 * 0.35) continue;
        const Vec3 p1 = p0 + flowerStates[i].peduncleLength * Pd.linear().col(2);
        double s = 0;
        const double d =
            segmentSegmentDistance(e0, e1, p0, p1, &s) - flowerStates[i].peduncleRadius;
        attempt.clearance = std::min(attempt.clearance, std::max(d, 0.0));
        // The edge sweeps at most ~2 mm per step (6 rad/s x 0.086 m / 240), less than the
        // peduncle diameter, so a crossing cannot be stepped over.
        if (d <= 0.0 && cutFault) {
          // Injected fault: the edge crosses the peduncle and does not sever it.
          if (attempt.reason.empty()) attempt.point = e0 + s * (e1 - e0);
          attempt.reason = "fault";
        } else if (d <= 0.0) {
          const Vec3 at = e0 + s * (e1 - e0);
          flowerStates[i].cut = true;
          splitPeduncle(static_cast<int>(i), (at - p0).dot(Pd.linear().col(2)));
          freeFlower(static_cast<int>(i), FlowerStatus::kFree);
          if (held == static_cast<int>(i)) flowers[i].carryStart = t;
          if (!attempt.success) {
            attempt.success = true;
            attempt.flowerId = flowerStates[i].id;
            attempt.point = at;
            attempt.reason.clear();
          }
        }
      }
    }
    if (bq >= kBladeClosed - 0.02 || !bladeCmdClosed) {
      cutAttempt = false;
      if (attempt.clearance > 1e8) attempt.clearance = std::numeric_limits<double>::infinity();
      if (!attempt.success && attempt.reason.empty()) attempt.reason = "missed";
      cuts.push_back(attempt);
      if (attempt.success) log::debug("twin: cut " + attempt.flowerId);
    }
  }

  void stepFlowers() {
    const double dt = opt.timeStep;
    const Pose X_Base_Map = X_Map_Base.inverse();
    const Vec3 bmin = robot.collectionBoxInsideMin, bmax = robot.collectionBoxInsideMax;
    for (std::size_t i = 0; i < flowers.size(); ++i) {
      Flower& f = flowers[i];
      FlowerStatus& st = flowerStates[i].status;
      if (st != FlowerStatus::kFree && st != FlowerStatus::kTorn) continue;
      if (f.slipping &&
          (fromBt(f.body->getCenterOfMassPosition()) - linkPose(linkTool0).translation()).norm() >
              0.15) {
        f.slipping = false;
        dw->removeRigidBody(f.body);
        dw->addRigidBody(f.body, kGroupFlowerFree, freeFlowerMask(static_cast<int>(i)));
        f.body->activate(true);
      }
      if (flowerStates[i].crushed) continue;  // passes through the robot: never in the box
      const Vec3 c = X_Base_Map * fromBt(f.body->getCenterOfMassPosition());
      const bool inside = (c.array() >= bmin.array()).all() && (c.array() <= bmax.array()).all();
      const bool slow = f.body->getLinearVelocity().length() < 0.05;
      f.restTime = inside && slow ? f.restTime + dt : 0.0;
      if (f.restTime > 0.25) {
        // Settled in the box: it rides with the platform from now on (kinematic base).
        f.X_Base_Body = X_Base_Map * fromBt(f.body->getWorldTransform());
        dw->removeRigidBody(f.body);
        st = FlowerStatus::kInBox;
        ++inBox;
      }
    }
  }

  void recordContacts() {
    armSnagForce = 0;
    for (auto& f : flowers)
      f.touchLeft = f.touchRight = false;
    jawTouchL = jawTouchR = false;
    const int nm = dispatcher->getNumManifolds();
    for (int m = 0; m < nm; ++m) {
      btPersistentManifold* pm = dispatcher->getManifoldByIndexInternal(m);
      const int nc = pm->getNumContacts();
      if (nc == 0) continue;
      int a = pm->getBody0()->getUserIndex(), b = pm->getBody1()->getUserIndex();
      if (a < 0 || b < 0) continue;
      if (objects[a].kind != ObjKind::kRobotLink) std::swap(a, b);
      if (objects[a].kind != ObjKind::kRobotLink) continue;
      double impulse = 0, depth = 0;
      bool near = false;
      for (int k = 0; k < nc; ++k) {
        const btManifoldPoint& p = pm->getContactPoint(k);
        impulse += p.getAppliedImpulse();
        if (p.getDistance() > 0.0005) continue;
        near = true;
        depth = std::max(depth, double(-p.getDistance()));
      }
      const ObjInfo& other = objects[b];
      if ((a == objFingerL || a == objFingerR) && other.kind != ObjKind::kLeaf &&
          other.kind != ObjKind::kRobotLink) {
        bool touch = false;
        for (int k = 0; k < nc && !touch; ++k)
          touch = pm->getContactPoint(k).getDistance() < kJawTouchGap;
        (a == objFingerL ? jawTouchL : jawTouchR) |= touch;
      }
      if (other.kind == ObjKind::kFlower) {
        // Woken after the loop: waking re-adds the body, which would release manifolds here.
        flowers[other.flower].wakeRequest = true;
        if (a == objFingerL) flowers[other.flower].touchLeft = true;
        if (a == objFingerR) flowers[other.flower].touchRight = true;
      }
      if (other.kind == ObjKind::kLeaf) {
        if (depth > 0) noteContact(a, b, opt.leafStiffness * depth, depth);
        continue;
      }
      if (!near && impulse <= 0) continue;
      // One pair may have several manifolds (compound children): their impulses add up.
      std::size_t k = 0;
      while (k < stepPairs.size() && (stepPairs[k].a != a || stepPairs[k].b != b))
        ++k;
      if (k == stepPairs.size()) stepPairs.push_back({a, b, 0.0, 0.0});
      stepPairs[k].impulse += impulse;
      stepPairs[k].depth = std::max(stepPairs[k].depth, depth);
    }
    for (const auto& sp : stepPairs) {
      const ObjInfo& o = objects[static_cast<std::size_t>(sp.b)];
      if (o.stub >= 0) {
        // A peduncle stub on the stem is as strong as the peduncle was: pressed harder (mean
        // over the window) it bends off the stem, and the contact reads its strength.
        const double mean = windowMean(contactRecord(sp.a, sp.b), sp.impulse);
        noteContact(sp.a, sp.b, std::min(mean, opt.peduncleBreakForce), sp.depth);
        if (mean > opt.peduncleBreakForce) stubBreaks.push_back(o.stub);
        continue;
      }
      if (o.kind == ObjKind::kStatic && !o.flexible &&
          sp.a != mb->getBaseCollider()->getUserIndex()) {
        armSnagForce = std::max(armSnagForce, sp.impulse / opt.timeStep);
        const bool baseMoving = twistTrue.vx != 0 || twistTrue.vy != 0 || twistTrue.wz != 0;
        if (baseMoving || tractionStall) {
          // The platform pushes the arm into rigid structure: the solver answers a kinematic
          // body with any force, the wheels carry at most their tractive limit (and stall).
          const double mean = windowMean(contactRecord(sp.a, sp.b), sp.impulse);
          noteContact(sp.a, sp.b, std::min(mean, tractionLimit()), sp.depth);
          continue;
        }
      }
      if (o.kind != ObjKind::kFlower || sp.a == objFingerL || sp.a == objFingerR) {
        noteImpulse(sp.a, sp.b, sp.impulse, sp.depth);  // the jaws: their force limit holds
        continue;
      }
      // A robot link on a free flower. Pressing it into the floor or structure, the kinematic
      // platform makes the solver answer with any force, the arm with its motors' (hundreds
      // of N). A real bloom gives way at its crushing strength, so it cannot carry more:
      // beyond it the flower is crushed and the contact reads the strength (README, "Crushed
      // flowers").
      Flower& f = flowers[static_cast<std::size_t>(o.flower)];
      const FlowerStatus status = flowerStates[static_cast<std::size_t>(o.flower)].status;
      const double mean = windowMean(contactRecord(sp.a, sp.b), sp.impulse);
      if (held == o.flower || (status != FlowerStatus::kFree && status != FlowerStatus::kTorn)) {
        noteContact(sp.a, sp.b, mean, sp.depth);  // in the jaws: the arm's force limits hold
        continue;
      }
      if (sp.depth > opt.flowerCrushDepth && f.deepStep != steps) {
        f.deepSteps = f.deepStep == steps - 1 ? f.deepSteps + 1 : 1;
        f.deepStep = steps;
      }
      const bool deep = f.deepStep == steps && f.deepSteps >= kCrushDepthSteps;
      noteContact(sp.a, sp.b, std::min(mean, opt.flowerCrushForce), sp.depth);
      if (mean > opt.flowerCrushForce || deep) f.crushRequest = crushPending = true;
    }
    stepPairs.clear();
  }

  // Stubs pressed beyond their strength (recordContacts): bent off the stem, gone.
  void breakStubs() {
    for (int k : stubBreaks) {
      btCollisionObject* stub = stubs[static_cast<std::size_t>(k)].get();
      if (!stub->getBroadphaseHandle()) continue;  // already gone (two links on it)
      dw->removeCollisionObject(stub);
      visuals[static_cast<std::size_t>(stubVisuals[static_cast<std::size_t>(k)])].visible = false;
      ++visualsRev;
      log::debug("twin: peduncle stub bent off " +
                 objects[static_cast<std::size_t>(stub->getUserIndex())].name);
    }
    stubBreaks.clear();
  }

  // Crushed flowers (requested by recordContacts): damage recorded, no more contacts with the
  // robot, and the bloom, flattened, keeps none of the solver's push.
  void crushFlowers() {
    if (!crushPending) return;
    crushPending = false;
    for (std::size_t i = 0; i < flowers.size(); ++i) {
      Flower& f = flowers[i];
      if (!f.crushRequest) continue;
      f.crushRequest = false;
      FlowerState& st = flowerStates[i];
      if (!st.crushed) st.crushedAt = t;
      st.crushed = true;
      if (st.status != FlowerStatus::kFree && st.status != FlowerStatus::kTorn) continue;
      dw->removeRigidBody(f.body);
      dw->addRigidBody(f.body, kGroupFlowerFree, freeFlowerMask(static_cast<int>(i)));
      f.body->setLinearVelocity(btVector3(0, 0, 0));
      f.body->setAngularVelocity(btVector3(0, 0, 0));
      f.body->activate(true);
      log::debug("twin: flower crushed " + st.id);
    }
  }
  struct StepPair {
    int a, b;
    double impulse, depth;
  };
  std::vector<StepPair> stepPairs;  // recordContacts scratch

  void wakeTouched() {
    for (std::size_t i = 0; i < flowers.size(); ++i)
      if (flowers[i].wakeRequest) {
        flowers[i].wakeRequest = false;
        wake(static_cast<int>(i));
      }
  }

  void stepBattery() {
    const double dt = opt.timeStep;
    const auto& B = opt.battery;
    const double v = std::hypot(twistRef.vx, twistRef.vy);
    double armW = 0;
    for (const auto& j : arm)
      armW += std::abs(effort(j) * mb->getJointVel(j.bt));
    powerW = B.idlePowerW +
             B.basePowerW * 0.5 *
                 (v / robot.base.maxSpeed + std::abs(twistRef.wz) / robot.base.maxYawRate) +
             B.armPowerPerWatt * armW;
    const Vec3 dock = world.data.floorMap.X_MapDock.translation();
    charging = std::hypot(pose.x - dock.x(), pose.y - dock.y()) < B.dockRadius && v < 0.01;
    const double net = (charging ? B.chargePowerW : 0.0) - powerW;
    soc = std::clamp(soc + net * dt / (B.capacityWh * 3600.0), 0.0, 1.0);
  }

  void applyExternalForces() {
    for (std::size_t i = 0; i < flowers.size(); ++i) {
      Flower& f = flowers[i];
      if (f.externalForce.isZero() || flowerStates[i].status == FlowerStatus::kInBox) continue;
      wake(static_cast<int>(i));
      f.body->activate(true);
      f.body->applyCentralForce(toBt(f.externalForce));
    }
  }

  void step() {
    stepBase();
    stepArm();
    updateLimits();
    applyExternalForces();
    dw->stepSimulation(btScalar(opt.timeStep), 0);
    t += opt.timeStep;
    ++steps;
    refreshFlowerStates();
    recordContacts();
    crushFlowers();
    breakStubs();
    wakeTouched();
    stepPeduncles();
    stepGripperLogic();
    stepCutter();
    stepFlowers();
    stepBattery();
  }
};

// ---------------------------------------------------------------------- Twin

Twin::Twin(const robots::RobotDescription& robot, const worlds::LoadedWorld& world,
           const TwinOptions& options)
    : impl_(std::make_unique<Impl>(robot, world, options)) {
  impl_->build();
}
Twin::~Twin() = default;

const TwinOptions& Twin::options() const {
  return impl_->opt;
}
const robots::RobotDescription& Twin::robot() const {
  return impl_->robot;
}
const worlds::LoadedWorld& Twin::world() const {
  return impl_->world;
}

void Twin::step() {
  impl_->step();
}
void Twin::advance(double seconds) {
  const auto n = static_cast<std::int64_t>(std::llround(seconds / impl_->opt.timeStep));
  for (std::int64_t i = 0; i < n; ++i)
    impl_->step();
}
double Twin::time() const {
  return impl_->t;
}
std::int64_t Twin::stepCount() const {
  return impl_->steps;
}

void Twin::setBasePose(const Pose2D& p) {
  impl_->pose = p;
  impl_->odomPose = p;
  impl_->twistRef = {};
  impl_->twistTrue = {};
  impl_->placeBase();
  impl_->bumped = false;
  impl_->baseDepth = impl_->platformOverlap(impl_->X_Map_Base);
  // Flowers already in the box ride along.
  impl_->refreshFlowerStates();
}
void Twin::commandWheelSpeeds(const robots::WheelSpeeds& s) {
  for (double v : s)
    if (!std::isfinite(v))
      throw Error(ErrorCode::kInvalidArgument, "twin", "wheel speeds", "must be finite");
  impl_->wheelCmd = s;
}
void Twin::commandTwist(const robots::BaseTwist& tw) {
  commandWheelSpeeds(robots::mecanumInverse(impl_->robot.mecanum, tw));
}
Pose2D Twin::basePose() const {
  return impl_->pose;
}
robots::BaseTwist Twin::baseTwist() const {
  return impl_->twistTrue;
}
Odometry Twin::odometry() const {
  Odometry o;
  o.stamp = impl_->t;
  o.pose = impl_->odomPose;
  o.twist = impl_->odomTwist;
  return o;
}
WheelEncoders Twin::encoders() const {
  WheelEncoders e;
  e.stamp = impl_->t;
  e.names.assign(impl_->robot.wheelJointNames.begin(), impl_->robot.wheelJointNames.end());
  e.positions.assign(impl_->encPos.begin(), impl_->encPos.end());
  e.velocities.assign(impl_->encVel.begin(), impl_->encVel.end());
  return e;
}

const std::array<std::string, 6>& Twin::armJointNames() const {
  return impl_->robot.armJointNames;
}
void Twin::setArmPositions(const robots::Joints6& q) {
  if (!q.allFinite())
    throw Error(ErrorCode::kInvalidArgument, "twin", "arm positions", "must be finite");
  impl_->setArm(q);
  impl_->mb->forwardKinematics(impl_->scratchQ, impl_->scratchV);
  impl_->mb->updateCollisionObjectWorldTransforms(impl_->scratchQ, impl_->scratchV);
}
void Twin::commandArmPositions(const robots::Joints6& q) {
  if (!q.allFinite())
    throw Error(ErrorCode::kInvalidArgument, "twin", "arm position targets", "must be finite");
  impl_->trajActive = false;
  for (int k = 0; k < 6; ++k) {
    impl_->arm[k].mode = JointCtl::Mode::kPosition;
    impl_->arm[k].target = q[k];
  }
}
void Twin::commandArmVelocities(const robots::Joints6& qd) {
  if (!qd.allFinite())
    throw Error(ErrorCode::kInvalidArgument, "twin", "arm velocity targets", "must be finite");
  impl_->trajActive = false;
  for (int k = 0; k < 6; ++k) {
    impl_->arm[k].mode = JointCtl::Mode::kVelocity;
    impl_->arm[k].velocity = qd[k];
  }
}
void Twin::executeTrajectory(const JointTrajectory& tr) {
  auto& I = *impl_;
  const std::string src = "joint trajectory";
  if (tr.points.empty() || tr.jointNames.empty())
    throw Error(ErrorCode::kInvalidArgument, src, "points", "needs joint names and points");
  std::vector<int> cols;
  for (const auto& n : tr.jointNames) {
    const auto it = std::find(I.robot.armJointNames.begin(), I.robot.armJointNames.end(), n);
    if (it == I.robot.armJointNames.end())
      throw Error(ErrorCode::kUnknownJoint, src, "joint '" + n + "'", "not an arm joint");
    const int k = static_cast<int>(it - I.robot.armJointNames.begin());
    if (std::find(cols.begin(), cols.end(), k) != cols.end())
      throw Error(ErrorCode::kDuplicateName, src, "joint '" + n + "'", "listed twice");
    cols.push_back(k);
  }
  const std::size_t nj = cols.size();
  double prev = -1e-12;
  for (std::size_t p = 0; p < tr.points.size(); ++p) {
    const auto& pt = tr.points[p];
    const std::string el = "points[" + std::to_string(p) + "]";
    if (pt.positions.size() != nj || (!pt.velocities.empty() && pt.velocities.size() != nj))
      throw Error(ErrorCode::kInvalidArgument, src, el, "positions/velocities size mismatch");
    if (!(pt.timeFromStart > prev) || !std::isfinite(pt.timeFromStart))
      throw Error(ErrorCode::kInvalidArgument, src, el + ".time_from_start",
                  "must increase strictly from >= 0");
    for (double v : pt.positions)
      if (!std::isfinite(v)) throw Error(ErrorCode::kInvalidArgument, src, el, "non-finite");
    prev = pt.timeFromStart;
  }
  I.trajJoints = cols;
  I.trajPoints.clear();
  if (tr.points.front().timeFromStart > 0) {
    JointTrajectoryPoint start;
    for (int k : cols)
      start.positions.push_back(I.mb->getJointPos(I.arm[k].bt));
    start.velocities.assign(nj, 0.0);
    start.timeFromStart = 0;
    I.trajPoints.push_back(start);
  }
  for (const auto& p : tr.points)
    I.trajPoints.push_back(p);
  // Velocities for the Hermite segments: given, else the mean of neighbouring slopes (0 ends).
  const auto& P = I.trajPoints;
  I.trajVel.assign(P.size(), std::vector<double>(nj, 0.0));
  for (std::size_t p = 0; p < P.size(); ++p)
    for (std::size_t c = 0; c < nj; ++c) {
      if (!P[p].velocities.empty()) {
        I.trajVel[p][c] = P[p].velocities[c];
      } else if (p > 0 && p + 1 < P.size()) {
        const double s0 = (P[p].positions[c] - P[p - 1].positions[c]) /
                          (P[p].timeFromStart - P[p - 1].timeFromStart);
        const double s1 = (P[p + 1].positions[c] - P[p].positions[c]) /
                          (P[p + 1].timeFromStart - P[p].timeFromStart);
        I.trajVel[p][c] = s0 * s1 > 0 ? 0.5 * (s0 + s1) : 0.0;
      }
    }
  for (int k : cols)
    I.arm[k].mode = JointCtl::Mode::kTrajectory;
  I.trajStart = I.t;
  I.trajActive = true;
}
bool Twin::trajectoryActive() const {
  return impl_->trajActive;
}
void Twin::stopArm() {
  impl_->trajActive = false;
  for (auto& j : impl_->arm) {
    j.mode = JointCtl::Mode::kVelocity;
    j.velocity = 0;
  }
}
robots::Joints6 Twin::armPositions() const {
  robots::Joints6 q;
  for (int k = 0; k < 6; ++k)
    q[k] = impl_->mb->getJointPos(impl_->arm[k].bt);
  return q;
}
robots::Joints6 Twin::armVelocities() const {
  robots::Joints6 q;
  for (int k = 0; k < 6; ++k)
    q[k] = impl_->mb->getJointVel(impl_->arm[k].bt);
  return q;
}
robots::Joints6 Twin::armEfforts() const {
  robots::Joints6 e;
  for (int k = 0; k < 6; ++k)
    e[k] = impl_->effort(impl_->arm[k]);
  return e;
}
JointState Twin::jointState() const {
  const auto& I = *impl_;
  JointState js;
  js.stamp = I.t;
  auto add = [&](const std::string& name, const JointCtl& c) {
    js.names.push_back(name);
    js.positions.push_back(I.mb->getJointPos(c.bt));
    js.velocities.push_back(I.mb->getJointVel(c.bt));
    js.efforts.push_back(I.effort(c));
  };
  for (int k = 0; k < 6; ++k)
    add(I.robot.armJointNames[k], I.arm[k]);
  add("finger_left_joint", I.fingerL);
  add("finger_right_joint", I.fingerR);
  add("blade_joint", I.blade);
  return js;
}

void Twin::commandGripper(double opening, double maxForce) {
  if (!std::isfinite(opening) || !std::isfinite(maxForce) || maxForce <= 0)
    throw Error(ErrorCode::kInvalidArgument, "twin", "gripper command",
                "opening must be finite and the force positive");
  impl_->gripTarget = std::clamp(opening, 0.0, 0.04);
  impl_->gripForce = maxForce;
}
double Twin::gripperOpening() const {
  return impl_->mb->getJointPos(impl_->fingerL.bt) + impl_->mb->getJointPos(impl_->fingerR.bt);
}
bool Twin::gripperHolding() const {
  return impl_->holding;
}
std::string Twin::heldFlower() const {
  return impl_->held < 0 ? std::string() : impl_->flowerStates[impl_->held].id;
}
void Twin::commandCutter(bool close) {
  impl_->bladeCmdClosed = close;
}
double Twin::bladeAngle() const {
  return impl_->mb->getJointPos(impl_->blade.bt);
}
bool Twin::bladeClosed() const {
  return bladeAngle() >= kBladeClosed - 0.02;
}
const std::vector<CutEvent>& Twin::cutEvents() const {
  return impl_->cuts;
}

const std::vector<FlowerState>& Twin::flowers() const {
  return impl_->flowerStates;
}
int Twin::flowerIndex(const std::string& id) const {
  for (std::size_t i = 0; i < impl_->flowerStates.size(); ++i)
    if (impl_->flowerStates[i].id == id) return static_cast<int>(i);
  return -1;
}
void Twin::releaseFlower(const std::string& id) {
  const int i = flowerIndex(id);
  if (i < 0) throw Error(ErrorCode::kInvalidArgument, "twin", "flower '" + id + "'", "unknown");
  if (impl_->flowerStates[i].status == FlowerStatus::kAttached) {
    impl_->flowerStates[i].cut = true;
    impl_->freeFlower(i, FlowerStatus::kFree);
  }
}
void Twin::applyFlowerForce(const std::string& id, const Vec3& force) {
  const int i = flowerIndex(id);
  if (i < 0)
    throw Error(ErrorCode::kInvalidArgument, "twin", "flower '" + id + "'",
                "unknown flower: cannot apply a force to it");
  if (!force.allFinite())
    throw Error(ErrorCode::kInvalidArgument, "twin", "flower '" + id + "'",
                "the applied force must be finite");
  impl_->flowers[static_cast<std::size_t>(i)].externalForce = force;
}
int Twin::flowersInBox() const {
  return impl_->inBox;
}
void Twin::restoreFlowerInBox(const std::string& id) {
  const int i = flowerIndex(id);
  if (i < 0)
    throw Error(ErrorCode::kInvalidArgument, "twin", "flower '" + id + "'",
                "unknown flower: cannot restore it into the box");
  impl_->restoreInBox(i);
}

void Twin::setFaults(const TwinFaults& f) {
  auto ok = [](double p) { return p >= 0.0 && p <= 1.0; };  // false for NaN
  if (!ok(f.graspSlipProbability) || !ok(f.cutFailureProbability))
    throw Error(ErrorCode::kInvalidArgument, "twin", "faults",
                "probabilities must lie in [0, 1], got grasp slip " +
                    std::to_string(f.graspSlipProbability) + ", cut failure " +
                    std::to_string(f.cutFailureProbability));
  impl_->faults = f;
}
const TwinFaults& Twin::faults() const {
  return impl_->faults;
}

void Twin::addObstacle(const std::string& name, const Pose& X, const Vec3& h) {
  auto& I = *impl_;
  const std::string where = "obstacle '" + name + "'";
  if (name.empty())
    throw Error(ErrorCode::kInvalidArgument, "twin", "obstacle", "needs a non-empty name");
  if (!X.matrix().allFinite() ||
      (X.linear() * X.linear().transpose() - Mat3::Identity()).norm() > 1e-6 ||
      X.linear().determinant() < 0)
    throw Error(ErrorCode::kInvalidArgument, "twin", where,
                "pose must be finite with a proper rotation");
  if (!h.allFinite() || !(h.minCoeff() > 0))
    throw Error(ErrorCode::kInvalidArgument, "twin", where,
                "half extents must be positive and finite");
  for (const auto& o : I.obstacles)
    if (o.name == name) throw Error(ErrorCode::kDuplicateName, "twin", where, "already present");
  Obstacle o;
  o.name = name;
  o.shape = std::make_unique<btBoxShape>(toBt(h));
  o.shape->setMargin(btScalar(I.opt.collisionMargin));
  o.object = std::make_unique<btCollisionObject>();
  o.object->setCollisionShape(o.shape.get());
  o.object->setWorldTransform(toBt(X));
  o.object->setFriction(0.8);
  o.object->setCollisionFlags(o.object->getCollisionFlags() | btCollisionObject::CF_STATIC_OBJECT);
  o.object->setActivationState(ISLAND_SLEEPING);  // never moves: no AABB update per step
  o.object->setUserIndex(I.addObj(ObjKind::kStatic, "obstacle/" + name));
  I.dw->addCollisionObject(o.object.get(), kGroupStatic,
                           kGroupArm | kGroupBlade | kGroupFlowerFree);
  Geometry g;
  g.name = name;
  g.shape.type = ShapeType::kBox;
  g.shape.size = 2.0 * h;
  I.extraGeometry.push_back(g);
  o.visual = static_cast<int>(I.visuals.size());
  I.visuals.push_back({&I.extraGeometry.back(), I.obstacleRgba, "obstacle/" + name,
                       static_cast<int>(I.robot.model.links.size()), X});
  ++I.visualsRev;
  I.obstacles.push_back(std::move(o));
  I.baseDepth = I.platformOverlap(I.X_Map_Base);  // dropped onto the platform: it may back out
}
void Twin::removeObstacle(const std::string& name) {
  auto& I = *impl_;
  auto it = std::find_if(I.obstacles.begin(), I.obstacles.end(),
                         [&](const Obstacle& o) { return o.name == name; });
  if (it == I.obstacles.end())
    throw Error(ErrorCode::kInvalidArgument, "twin", "obstacle '" + name + "'",
                "unknown obstacle: cannot remove it");
  I.dw->removeCollisionObject(it->object.get());
  I.visuals[static_cast<std::size_t>(it->visual)].visible = false;
  ++I.visualsRev;
  I.obstacles.erase(it);
  // The platform may now stand free of what it was pushing into.
  I.baseDepth = I.platformOverlap(I.X_Map_Base);
}
std::vector<std::string> Twin::obstacleNames() const {
  std::vector<std::string> n;
  for (const auto& o : impl_->obstacles)
    n.push_back(o.name);
  return n;
}
bool Twin::baseBumped() const {
  return impl_->bumped;
}
const std::vector<ContactRecord>& Twin::contacts() const {
  return impl_->contacts;
}

Pose Twin::robotLinkPose(const std::string& link) const {
  return impl_->linkPose(impl_->robot.model.linkIndex(link));
}
Pose Twin::X_Map_ColorOptical() const {
  return impl_->linkPose(impl_->linkColor);
}
Pose Twin::X_Map_DepthOptical() const {
  return impl_->linkPose(impl_->linkDepth);
}

BatteryState Twin::battery() const {
  BatteryState b;
  b.stamp = impl_->t;
  b.stateOfCharge = impl_->soc;
  // Simple lithium curve: 22 V empty, 25.2 V full.
  b.voltage = 22.0 + 3.2 * impl_->soc;
  b.current = (impl_->charging ? impl_->opt.battery.chargePowerW : 0.0) / b.voltage -
              impl_->powerW / b.voltage;
  b.charging = impl_->charging;
  return b;
}

LaserScan Twin::laserScan() {
  auto& I = *impl_;
  const LaserOptions& L = I.opt.laser;
  LaserScan s;
  s.stamp = I.t;
  s.angleMin = L.angleMin;
  s.angleMax = L.angleMax;
  s.angleIncrement = L.beams > 1 ? (L.angleMax - L.angleMin) / (L.beams - 1) : 0.0;
  s.rangeMin = L.rangeMin;
  s.rangeMax = L.rangeMax;
  s.ranges.resize(static_cast<std::size_t>(L.beams));
  const Pose X = I.X_Map_Base * L.X_Base_Laser;
  const btVector3 from = toBt(Vec3(X.translation()));
  struct Cb : btCollisionWorld::ClosestRayResultCallback {
    Cb(const btVector3& a, const btVector3& b) : ClosestRayResultCallback(a, b) {}
    bool needsCollision(btBroadphaseProxy* p) const override {
      // The world (static, leaves, flowers), never the robot itself.
      return (p->m_collisionFilterGroup &
              (kGroupStatic | kGroupLeaf | kGroupFlowerAttached | kGroupFlowerFree)) != 0;
    }
  };
  for (int k = 0; k < L.beams; ++k) {
    const double a = L.angleMin + k * s.angleIncrement;
    const Vec3 d = X.linear() * Vec3(std::cos(a), std::sin(a), 0.0);
    const btVector3 to = toBt(Vec3(X.translation() + L.rangeMax * d));
    Cb cb(from, to);
    I.dw->rayTest(from, to, cb);
    float r = std::numeric_limits<float>::infinity();
    if (cb.hasHit()) {
      double range = cb.m_closestHitFraction * L.rangeMax;
      if (L.rangeNoise > 0) range += L.rangeNoise * I.noise.gaussian();
      if (range >= L.rangeMin && range <= L.rangeMax) r = static_cast<float>(range);
    }
    s.ranges[static_cast<std::size_t>(k)] = r;
  }
  return s;
}

const std::vector<VisualItem>& Twin::visualItems() const {
  return impl_->visuals;
}
std::uint64_t Twin::visualsRevision() const {
  return impl_->visualsRev;
}
Pose Twin::anchorPose(int anchor) const {
  const int nr = static_cast<int>(impl_->robot.model.links.size());
  if (anchor < nr) return impl_->linkPose(anchor);
  if (anchor == nr) return Pose::Identity();
  return impl_->flowerStates[static_cast<std::size_t>(anchor - nr - 1)].X_Map_Peduncle;
}
const worlds::GreenhouseSpec::Lighting& Twin::lighting() const {
  return impl_->world.data.spec.lighting;
}
double Twin::gaussian() {
  return impl_->noise.gaussian();
}
double Twin::uniform01() {
  return impl_->noise.uniform01();
}

}  // namespace fiore::twin
