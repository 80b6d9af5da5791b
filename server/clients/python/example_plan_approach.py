#!/usr/bin/env python3
"""Loads the default greenhouse, picks a ripe reachable flower, drives the base beside it and
plans the arm to the pre-grasp pose eta in front of the cut point (tool z toward the bed,
camera above the jaws). Start a server first: `fiore serve --socket /tmp/fiore.sock`.

    python3 example_plan_approach.py [--socket PATH] [--eta 0.35]
"""
import argparse
import math
import sys

from fiore_client import FioreClient, FioreError


def quat_from_matrix(R):
    """(x, y, z, w) of a rotation matrix given as rows."""
    t = R[0][0] + R[1][1] + R[2][2]
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        return [(R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s, (R[1][0] - R[0][1]) / s, 0.25 * s]
    i = max(range(3), key=lambda k: R[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + R[i][i] - R[j][j] - R[k][k]) * 2
    q = [0.0, 0.0, 0.0, (R[k][j] - R[j][k]) / s]
    q[i] = 0.25 * s
    q[j] = (R[j][i] + R[i][j]) / s
    q[k] = (R[k][i] + R[i][k]) / s
    return q


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--socket", default=None)
    ap.add_argument("--eta", type=float, default=0.35)
    args = ap.parse_args()
    with FioreClient(args.socket) as c:
        w = c.call("world.load", source="default")
        print("world %s: %d plants, %d ripe flowers" % (w["name"], w["plants"], w["ripe"]))
        flowers = c.call("world.describe", flowers=True)["flowers"]
        home = {"arm_joint_1": 0.0, "arm_joint_2": 1.4, "arm_joint_3": -0.7,
                "arm_joint_4": 0.0, "arm_joint_5": 0.87, "arm_joint_6": math.pi / 2}
        for f in flowers:
            if not (f["ripe"] and f.get("reachable_after_approach")):
                continue
            base = c.call("plan.base", plant_id=f["plant_id"], approach=True)
            print("flower %s: base path %.2f m to the stop of %s" % (f["id"], base["length"], f["plant_id"]))
            bx, by = f["approach_base"]
            # Approach axis u: horizontal, from the base toward the bed.
            side = 1.0 if by > f["cut_point"][1] else -1.0
            u = [0.0, -side, 0.0]
            y = [0.0, 0.0, -1.0]
            x = [y[1] * u[2] - y[2] * u[1], y[2] * u[0] - y[0] * u[2], y[0] * u[1] - y[1] * u[0]]
            R = [[x[0], y[0], u[0]], [x[1], y[1], u[1]], [x[2], y[2], u[2]]]
            goal = [f["cut_point"][i] - args.eta * u[i] for i in range(3)]
            try:
                plan = c.call("plan.arm",
                              start_state={"base": {"x": bx, "y": by, "yaw": 0.0}, "joints": home},
                              goal={"pose": {"position": goal, "orientation": quat_from_matrix(R)},
                                    "position_tolerance": 0.005, "orientation_tolerance": 0.05},
                              planner_id="RRTConnect", allowed_planning_time=2.0,
                              num_planning_attempts=2, max_velocity_scaling_factor=0.5,
                              include_trajectory=True)
            except FioreError as e:
                print("  plan.arm failed (%s), trying the next flower" % e)
                continue
            traj = plan["trajectory"]
            print("  arm plan: %d waypoints, %d trajectory points, %.2f s long, planned in %.3f s"
                  % (len(plan["path"]), len(traj["points"]), traj["points"][-1]["time_from_start"],
                     plan["planning_time"]))
            return 0
    print("no flower could be approached", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
