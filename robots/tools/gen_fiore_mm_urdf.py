#!/usr/bin/env python3
"""Writes robots/fiore_mm.urdf. Run from anywhere: python3 robots/tools/gen_fiore_mm_urdf.py

The URDF is generated so that the inertias follow the solid-body formulas of the very
primitives used for collision, and the arm joint origins are the DH chain of
robots/kinematics/arm_kinematics.hpp: joint i+1 origin in arm_link_i = Tz(d_i) Tx(a_i) Rx(alpha_i).
Edit the numbers here, re-run, and the tests in tests/robots check the result.
"""
import math
import os
import sys

PI = math.pi
HALF_PI = PI / 2.0
A2, D4, D6 = 0.40, 0.40, 0.15
ARM_BASE_XYZ = (0.22, 0.0, 0.75)  # arm_base_link (DH frame 0) in base_link
CAM_Y, CAM_Z = -0.065, -0.070     # camera_color_optical_frame in tool0 (pure translation)
DEPTH_X = -0.0275                 # depth sensor beside the colour sensor (tool0 x)


def f(v):
    return repr(float(v))


def xyz(v):
    return " ".join(f(c) for c in v)


def origin(p=(0, 0, 0), rpy=(0, 0, 0)):
    return '<origin xyz="%s" rpy="%s"/>' % (xyz(p), xyz(rpy))


def box_inertia(m, sx, sy, sz):
    return (m * (sy * sy + sz * sz) / 12, m * (sx * sx + sz * sz) / 12, m * (sx * sx + sy * sy) / 12)


def cyl_inertia(m, r, h):  # axis along local z
    i = m * (3 * r * r + h * h) / 12
    return (i, i, m * r * r / 2)


def sphere_inertia(m, r):
    i = 2 * m * r * r / 5
    return (i, i, i)


class Link:
    def __init__(self, name):
        self.name = name
        self.parts = []  # (shape xml, origin xml, material)
        self.inertial = None


    def box(self, size, p=(0, 0, 0), rpy=(0, 0, 0), mat="grey", name=""):
        self.parts.append(('<box size="%s"/>' % xyz(size), origin(p, rpy), mat, name))
        return self

    def cyl(self, r, h, p=(0, 0, 0), rpy=(0, 0, 0), mat="grey", name=""):
        self.parts.append(('<cylinder radius="%s" length="%s"/>' % (f(r), f(h)), origin(p, rpy), mat,
                           name))
        return self

    def sphere(self, r, p=(0, 0, 0), mat="grey", name=""):
        self.parts.append(('<sphere radius="%s"/>' % f(r), origin(p), mat, name))
        return self

    def mass(self, m, moments, p=(0, 0, 0), rpy=(0, 0, 0)):
        self.inertial = (m, moments, p, rpy)
        return self

    def xml(self):
        out = ['  <link name="%s">' % self.name]
        if self.inertial:
            m, (ixx, iyy, izz), p, rpy = self.inertial
            out.append('    <inertial>')
            out.append('      ' + origin(p, rpy))
            out.append('      <mass value="%s"/>' % f(m))
            out.append('      <inertia ixx="%.9g" ixy="0" ixz="0" iyy="%.9g" iyz="0" izz="%.9g"/>'
                       % (ixx, iyy, izz))
            out.append('    </inertial>')
        for i, (shape, org, mat, name) in enumerate(self.parts):
            nm = name or "%s_%d" % (self.name, i)
            out.append('    <visual name="%s">' % nm)
            out.append('      ' + org)
            out.append('      <geometry>%s</geometry>' % shape)
            out.append('      <material name="%s"/>' % mat)
            out.append('    </visual>')
            out.append('    <collision name="%s">' % nm)
            out.append('      ' + org)
            out.append('      <geometry>%s</geometry>' % shape)
            out.append('    </collision>')
        out.append('  </link>')
        return "\n".join(out)


def frame(name):
    """A pure frame (no geometry). core's loader, like Bullet, wants mass on every moving link,
    so frames carry a negligible 1 g point-like inertia (sphere of 5 mm)."""
    return Link(name).mass(0.001, sphere_inertia(0.001, 0.005))


def joint(name, jtype, parent, child, p=(0, 0, 0), rpy=(0, 0, 0), axis=None, limit=None,
          dynamics=None, comment=None):
    out = []
    if comment:
        out.append('  <!-- %s -->' % comment)
    out.append('  <joint name="%s" type="%s">' % (name, jtype))
    out.append('    <parent link="%s"/>' % parent)
    out.append('    <child link="%s"/>' % child)
    out.append('    ' + origin(p, rpy))
    if axis:
        out.append('    <axis xyz="%s"/>' % xyz(axis))
    if limit:
        lo, hi, eff, vel = limit
        if lo is None:
            out.append('    <limit effort="%s" velocity="%s"/>' % (f(eff), f(vel)))
        else:
            out.append('    <limit lower="%s" upper="%s" effort="%s" velocity="%s"/>'
                       % (f(lo), f(hi), f(eff), f(vel)))
    if dynamics:
        out.append('    <dynamics damping="%s" friction="%s"/>' % (f(dynamics[0]), f(dynamics[1])))
    out.append('  </joint>')
    return "\n".join(out)


materials = {
    "chassis_blue": (0.12, 0.28, 0.55, 1.0),
    "rubber_black": (0.08, 0.08, 0.08, 1.0),
    "box_green": (0.20, 0.55, 0.25, 1.0),
    "aluminium": (0.78, 0.79, 0.80, 1.0),
    "arm_white": (0.93, 0.93, 0.92, 1.0),
    "joint_grey": (0.35, 0.36, 0.38, 1.0),
    "gripper_brown": (0.55, 0.36, 0.20, 1.0),
    "blade_steel": (0.70, 0.72, 0.76, 1.0),
    "camera_black": (0.10, 0.10, 0.12, 1.0),
}

links, joints = [], []

# --- platform ---------------------------------------------------------------------------
# base_link: platform centre on the floor. Deck slab 0.80 x 0.56 from 0.22 to 0.40 m above the
# wheels (top at 0.20 m), and a lower body 0.80 x 0.38 between the wheels.
base = Link("base_link").mass(48.0, box_inertia(48.0, 0.80, 0.56, 0.35), (0, 0, 0.225))
base.box((0.80, 0.56, 0.18), (0, 0, 0.31), mat="chassis_blue", name="deck")
base.box((0.80, 0.38, 0.17), (0, 0, 0.135), mat="chassis_blue", name="lower_body")
links.append(base)
for tag, x, y in (("fl", 0.30, 0.24), ("fr", 0.30, -0.24), ("rl", -0.30, 0.24), ("rr", -0.30, -0.24)):
    w = Link("wheel_%s" % tag).mass(2.5, cyl_inertia(2.5, 0.10, 0.08), rpy=(HALF_PI, 0, 0))
    w.cyl(0.10, 0.08, rpy=(HALF_PI, 0, 0), mat="rubber_black", name="wheel_%s" % tag)
    links.append(w)
    joints.append(joint("wheel_%s_joint" % tag, "continuous", "base_link", "wheel_%s" % tag,
                        (x, y, 0.10), axis=(0, 1, 0), limit=(None, None, 30.0, 15.0),
                        dynamics=(0.05, 0.0),
                        comment="Mecanum wheel, rollers at 45 deg; +q rolls forward; 15 rad/s covers "
                                "0.8 m/s with 1 rad/s yaw"))

# Collection box on the rear deck, open at the top. Frame: centre of its floor's underside on the
# deck. Outer 0.28 x 0.40 x 0.25 m, walls and floor 0.01 m: inside x +-0.13, y +-0.19, z 0.01..0.25.
BOX_X, BOX_L, BOX_W, BOX_H, T = -0.24, 0.28, 0.40, 0.25, 0.01
cb = Link("collection_box").mass(1.5, box_inertia(1.5, BOX_L, BOX_W, BOX_H), (0, 0, BOX_H / 2))
cb.box((BOX_L, BOX_W, T), (0, 0, T / 2), mat="box_green", name="box_floor")
cb.box((T, BOX_W, BOX_H), (BOX_L / 2 - T / 2, 0, BOX_H / 2), mat="box_green", name="box_wall_front")
cb.box((T, BOX_W, BOX_H), (-BOX_L / 2 + T / 2, 0, BOX_H / 2), mat="box_green", name="box_wall_rear")
cb.box((BOX_L - 2 * T, T, BOX_H), (0, BOX_W / 2 - T / 2, BOX_H / 2), mat="box_green",
       name="box_wall_left")
cb.box((BOX_L - 2 * T, T, BOX_H), (0, -BOX_W / 2 + T / 2, BOX_H / 2), mat="box_green",
       name="box_wall_right")
links.append(cb)
joints.append(joint("collection_box_joint", "fixed", "base_link", "collection_box",
                    (BOX_X, 0, 0.40),
                    comment="open-topped collection box on the rear deck; inside volume in "
                            "base_link x -0.37..-0.11, y -0.19..0.19, z 0.41..0.65 (opening)"))

# 2-D safety laser scanner (MPO-500 class) in the front bumper, scan plane 0.30 m above the floor
# (twin::LaserOptions' default X_Base_Laser; the twin reads it from here). A pure frame without
# geometry: footprints and collision models stay as they were.
links.append(frame("laser_link"))
joints.append(joint("laser_joint", "fixed", "base_link", "laser_link", (0.42, 0, 0.30),
                    comment="front laser scanner, x forward, scan plane z = 0.30 m"))

# --- arm ----------------------------------------------------------------------------------
# arm_base_link = DH frame 0 at the shoulder (joint 1 and 2 axes meet here); it carries the
# pedestal column down to the deck (0.35 m below).
ab = Link("arm_base_link").mass(6.0, cyl_inertia(6.0, 0.07, 0.27), (0, 0, -0.215))
ab.cyl(0.07, 0.27, (0, 0, -0.215), mat="aluminium", name="pedestal_column")
ab.box((0.20, 0.20, 0.01), (0, 0, -0.345), mat="aluminium", name="pedestal_foot")
links.append(ab)
joints.append(joint("arm_mount_joint", "fixed", "base_link", "arm_base_link", ARM_BASE_XYZ,
                    comment="shoulder on a pedestal, forward of the platform centre"))

# Link frames: arm_link_i = DH frame (i-1) rotated by q_i about its z, so that the origin of
# joint i+1 in arm_link_i is the constant Tz(d_i) Tx(a_i) Rx(alpha_i).
l1 = Link("arm_link_1").mass(3.5, cyl_inertia(3.5, 0.065, 0.13), rpy=(HALF_PI, 0, 0))
l1.cyl(0.065, 0.08, (0, 0, -0.04), mat="joint_grey", name="turret")
# Shoulder housing along the joint-2 axis (link 1's -y), long enough to carry the offset beam.
l1.cyl(0.065, 0.21, (0, -0.0375, 0), (HALF_PI, 0, 0), mat="joint_grey", name="shoulder_housing")
# The upper-arm beam is offset 0.095 m along the shoulder/elbow axis (z2) so the forearm, which
# lies in the plane z2 = 0, can fold past it (the DH axes are unchanged: d3 = 0).
l2 = Link("arm_link_2").mass(4.0, cyl_inertia(4.0, 0.045, 0.40), (A2 / 2, 0, 0.095),
                             (0, HALF_PI, 0))
l2.cyl(0.045, 0.28, (A2 / 2, 0, 0.095), (0, HALF_PI, 0), mat="arm_white", name="upper_arm")
l2.cyl(0.055, 0.19, (A2, 0, 0.045), mat="joint_grey", name="elbow_housing")
l3 = Link("arm_link_3").mass(1.5, cyl_inertia(1.5, 0.045, 0.08), (0, -0.04, 0), (HALF_PI, 0, 0))
l3.cyl(0.045, 0.08, (0, -0.04, 0), (HALF_PI, 0, 0), mat="joint_grey", name="elbow_block")
l4 = Link("arm_link_4").mass(2.5, cyl_inertia(2.5, 0.04, 0.26), (0, 0, 0.21))
l4.cyl(0.04, 0.26, (0, 0, 0.21), mat="arm_white", name="forearm")
# Spherical wrist housing: stays 0.05 m around the wrist centre whatever q5, q6.
l5 = Link("arm_link_5").mass(1.2, sphere_inertia(1.2, 0.05))
l5.sphere(0.05, mat="joint_grey", name="wrist_housing")
# arm_link_6: flange + gripper palm (the wrist centre is its origin, tool0 is D6 ahead).
l6 = Link("arm_link_6").mass(0.8, box_inertia(0.8, 0.10, 0.05, 0.06), (0, 0, 0.08))
l6.cyl(0.04, 0.03, (0, 0, 0.06), mat="joint_grey", name="flange")
l6.box((0.10, 0.05, 0.03), (0, 0, 0.09), mat="gripper_brown", name="palm")
links += [l1, l2, l3, l4, l5, l6]

dh = [(0.0, HALF_PI, 0.0), (A2, 0.0, 0.0), (0.0, HALF_PI, 0.0), (0.0, -HALF_PI, D4),
      (0.0, HALF_PI, 0.0), (0.0, 0.0, D6)]  # (a, alpha, d)
arm_limits = [(-3.05, 3.05, 60.0, 1.2), (-2.25, 2.25, 60.0, 1.2),
              (HALF_PI - 2.6, HALF_PI + 2.6, 30.0, 1.4), (-3.05, 3.05, 12.0, 1.6),
              (-2.2, 2.2, 12.0, 1.6), (-6.2, 6.2, 8.0, 1.6)]
parents = ["arm_base_link"] + ["arm_link_%d" % i for i in range(1, 6)]
for i in range(6):
    if i == 0:
        p, rpy = (0, 0, 0), (0, 0, 0)
    else:
        a, alpha, d = dh[i - 1]
        # Tz(d) Tx(a) Rx(alpha) = translation (a, 0, d), then roll alpha.
        p, rpy = (a, 0, d), (alpha, 0, 0)
    lo, hi, eff, vel = arm_limits[i]
    joints.append(joint("arm_joint_%d" % (i + 1), "revolute", parents[i], "arm_link_%d" % (i + 1), p,
                        rpy, axis=(0, 0, 1), limit=(lo, hi, eff, vel), dynamics=(0.1, 0.0),
                        comment="DH row %d of Table 4.1" % i if i else "DH joint 1 (frame 0)"))
a, alpha, d = dh[5]
joints.append(joint("tool0_joint", "fixed", "arm_link_6", "tool0", (a, 0, d), (alpha, 0, 0),
                    comment="DH frame 6: tool centre point between the jaw tips, z = approach"))
links.append(frame("tool0"))

# --- gripper: parallel jaws along tool0 x, blade beside them (tool0 y = +0.02) -------------
for tag, sgn in (("left", 1.0), ("right", -1.0)):
    fl = Link("finger_%s" % tag).mass(0.05, box_inertia(0.05, 0.012, 0.024, 0.055),
                                      (sgn * 0.006, 0, 0.0275))
    fl.box((0.012, 0.024, 0.055), (sgn * 0.006, 0, 0.0275), mat="gripper_brown",
           name="jaw_%s" % tag)
    links.append(fl)
    joints.append(joint("finger_%s_joint" % tag, "prismatic", "tool0", "finger_%s" % tag,
                        (0, 0, -0.045), axis=(sgn, 0, 0), limit=(0.0, 0.02, 40.0, 0.05),
                        comment="jaw face at x = %s q; opening = q_left + q_right (0-40 mm)"
                        % ("+" if sgn > 0 else "-")))
bl = Link("blade").mass(0.02, box_inertia(0.02, 0.012, 0.002, 0.08), (0, 0, 0.04))
bl.box((0.012, 0.002, 0.08), (0, 0, 0.04), mat="blade_steel", name="blade")
links.append(bl)
joints.append(joint("blade_joint", "revolute", "tool0", "blade", (0.03, 0.02, -0.04),
                    axis=(0, -1, 0), limit=(0.0, 0.95, 5.0, 6.0),
                    comment="scissor blade: 0 = open (along +z outside the jaws), 0.95 = closed "
                            "across the jaw gap in the plane y = 0.02 of tool0"))
links.append(frame("blade_edge"))
joints.append(joint("blade_edge_joint", "fixed", "blade", "blade_edge", (-0.006, 0, 0),
                    comment="cutting edge: segment from this origin along +z, 0.08 m; cut plane "
                            "normal = y"))

# --- camera (eye-in-hand, Gen3-like vision module) ------------------------------------------
# camera_link: ROS body convention (x forward = tool0 z, y left = -tool0 x, z up = -tool0 y).
# Body 0.025 deep behind the sensors (tool0 z -0.095..-0.07, clear of the wrist sphere), and a
# bracket down to the palm.
cam = Link("camera_link").mass(0.1, box_inertia(0.1, 0.025, 0.09, 0.025), (-0.0125, 0, 0))
cam.box((0.025, 0.09, 0.025), (-0.0125, 0, 0), mat="camera_black", name="camera_body")
cam.box((0.015, 0.04, 0.0275), (-0.0125, 0, -0.02625), mat="camera_black", name="camera_bracket")
links.append(cam)
joints.append(joint("camera_joint", "fixed", "tool0", "camera_link", (0, CAM_Y, CAM_Z),
                    (HALF_PI, -HALF_PI, 0),
                    comment="thesis eq. 4.38: camera behind and above the tool point"))
OPT = (-HALF_PI, 0, -HALF_PI)
links.append(frame("camera_color_optical_frame"))
joints.append(joint("camera_color_optical_joint", "fixed", "camera_link",
                    "camera_color_optical_frame", (0, 0, 0), OPT,
                    comment="z forward, x right, y down; X_tool0_optical = (0, y_c, z_c)"))
links.append(frame("camera_depth_optical_frame"))
joints.append(joint("camera_depth_optical_joint", "fixed", "camera_link",
                    "camera_depth_optical_frame", (0, -DEPTH_X, 0), OPT,
                    comment="depth sensor 27.5 mm beside the colour sensor"))

out = ['<?xml version="1.0"?>',
       '<!-- fiore_mm: Mecanum platform + 6-DOF arm (thesis Table 4.1) + gripper, blade, camera.',
       '     GENERATED by robots/tools/gen_fiore_mm_urdf.py; edit that and re-run. Frames and',
       '     numbers: robots/README.md. -->',
       '<robot name="fiore_mm">']
for name, rgba in materials.items():
    out.append('  <material name="%s"><color rgba="%s"/></material>' % (name, xyz(rgba)))
out += [l.xml() for l in links]
out += joints
out.append('</robot>')
# Optional argument: where to write (the test writes elsewhere and compares with the file).
default_path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fiore_mm.urdf")
path = sys.argv[1] if len(sys.argv) > 1 else default_path
with open(path, "w") as fh:
    fh.write("\n".join(out) + "\n")
print("wrote", os.path.normpath(path))
