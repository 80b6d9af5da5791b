#!/usr/bin/env python3
"""Where the reach misses lie: for each run directory of `fiore run` (journal.sqlite, report.json,
world/ground_truth.json), every attempt on a ripe flower finally missed as approach_blocked,
plan_failed or grasp_missed, placed in the base / shoulder frame of the stop it was tried from,
plus success rates of all attempts on ripe flowers binned by the same quantities.

Usage: bench/mission/reach_misses.py RUN_DIR... [--table]

Geometry (robots/README.md): shoulder at (0.22, 0, 0.75) in base_link; with a horizontal
approach the wrist centre lies d6 = 0.15 m behind the tool point and must be within
a2 + d4 = 0.80 m of the shoulder. The "lateral" wrist assumes the approach along base_link y.
The base pose of an attempt is the last journaled estimate before the attempt started (the base
does not move during a harvest). The scoring fields (true id, stem positions) come from the
ground truth; the positions are the perceived ones.
"""
import collections
import json
import math
import os
import sqlite3
import sys

SHOULDER_X, SHOULDER_Z, D6, WRIST_REACH = 0.22, 0.75, 0.15, 0.80
REACH_REASONS = {"approach_blocked", "plan_failed", "grasp_missed"}


def attempts(run):
    db = sqlite3.connect(os.path.join(run, "journal.sqlite"))
    gt = json.load(open(os.path.join(run, "world", "ground_truth.json")))
    stems = {p["id"]: p["base"] for p in gt["plants"]}
    ripe = {f["id"]: f["ripe"] for f in gt["flowers"]}
    rep = json.load(open(os.path.join(run, "report.json")))
    missed = {f: m["reason"] for m in rep["missed_by_reason"] for f in m["flowers"]}
    poses = db.execute("select sim_time, ex, ey, eyaw from poses order by id").fetchall()
    out = []
    q = ("select label, plant, px, py, pz, result, reason, start_sim, true_id from flowers "
         "order by id")
    for label, plant, px, py, pz, res, reason, t0, tid in db.execute(q):
        if not tid or not ripe.get(tid) or plant not in stems:
            continue
        pose = None
        for s in poses:
            if s[0] <= t0 + 1e-6:
                pose = s
        if pose is None:
            continue
        _, bx, by, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)

        def to_base(x, y):
            return c * (x - bx) + s * (y - by), -s * (x - bx) + c * (y - by)

        xb, yb = to_base(px, py)
        sx, sy = to_base(*stems[plant][:2])
        side = 1.0 if sy > 0 else -1.0
        ahead, dz = xb - SHOULDER_X, pz - SHOULDER_Z
        out.append(dict(
            run=os.path.basename(os.path.normpath(run)), label=label, tid=tid,
            aisle=label.split("@")[1].split("/")[0], result=res, reason=reason,
            final=missed.get(tid, "in_box_or_other"), ahead=ahead, lateral=side * yb, z=pz,
            horizontal=math.hypot(ahead, yb),
            wrist=math.sqrt(ahead ** 2 + (abs(yb) - D6) ** 2 + dz ** 2),
            from_stem=side * (yb - sy), along_stem=xb - sx))
    return out


def table(rows):
    print("| run | flower | final | aisle | attempt | ahead of shoulder | lateral from base | z "
          "| wrist from shoulder | from stem: lateral (+ beyond), along |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['run']} | {r['tid']} | {r['final']} | {r['aisle']} | "
              f"{r['reason'] or r['result']} | {r['ahead']:+.2f} | {r['lateral']:.2f} | "
              f"{r['z']:.2f} | {r['wrist']:.2f} | {r['from_stem']:+.2f}, {r['along_stem']:+.2f} |")


def bins(rows, key, edges, name):
    print(f"\n{name}")
    print("| bin | attempts | harvested | reach miss |")
    print("|---|---|---|---|")
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = [r for r in rows if lo <= key(r) < hi]
        if not sel:
            continue
        h = sum(r["result"] == "harvested" for r in sel)
        m = sum(r["reason"] in REACH_REASONS for r in sel)
        print(f"| [{lo:.2f}, {hi:.2f}) | {len(sel)} | {h} ({100 * h / len(sel):.0f} %) "
              f"| {m} ({100 * m / len(sel):.0f} %) |")


def main(argv):
    runs = [a for a in argv if not a.startswith("--")]
    if not runs:
        print(__doc__)
        return 2
    rows = [r for run in runs for r in attempts(run)]
    misses = [r for r in rows if r["final"] in REACH_REASONS]
    if "--table" in argv:
        table(misses)
    uniq = {(r["run"], r["tid"]) for r in misses}
    print(f"\nripe flowers finally missed by reach reasons: {len(uniq)}, their attempts: "
          f"{len(misses)}; wrist beyond {WRIST_REACH} m: "
          f"{sum(r['wrist'] > WRIST_REACH for r in misses)} (max "
          f"{max((r['wrist'] for r in misses), default=0):.2f} m); within 0.10 m of the stem "
          f"laterally: {sum(abs(r['from_stem']) < 0.10 for r in misses)}")
    per = collections.Counter(sum(1 for r in misses if (r["run"], r["tid"]) == u) for u in uniq)
    print("attempts per missed flower:", dict(sorted(per.items())))
    print(f"all attempts on ripe flowers: {len(rows)}")
    bins(rows, lambda r: r["wrist"], [0, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0],
         "wrist centre from the shoulder (m)")
    bins(rows, lambda r: abs(r["ahead"]), [0, 0.1, 0.2, 0.3, 0.4, 0.6],
         "|flower ahead of / behind the shoulder| (m)")
    bins(rows, lambda r: r["from_stem"], [-0.25, -0.15, -0.10, -0.05, 0.05, 0.10, 0.15, 0.25],
         "flower lateral from its stem (m, + = beyond the stem)")
    bins(rows, lambda r: r["z"], [0.3, 0.5, 0.7, 0.9, 1.1, 1.3], "flower height (m)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
