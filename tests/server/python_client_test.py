#!/usr/bin/env python3
"""Spawns `fiore serve` on a private socket (and loopback TCP with a token), drives it with the
standard-library client and runs the approach example against it.
Usage: python_client_test.py FIORE_BINARY CLIENT_DIR"""
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

fiore, client_dir = sys.argv[1], sys.argv[2]
sys.path.insert(0, client_dir)
from fiore_client import FioreClient, FioreError  # noqa: E402

failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


tmp = tempfile.mkdtemp(prefix="fiore_py_")
os.chmod(tmp, 0o700)
sock = os.path.join(tmp, "fiore.sock")
proc = subprocess.Popen([fiore, "serve", "--socket", sock, "--tcp", "0", "--token", "tok3n",
                         "--workers", "2"], stdout=subprocess.PIPE, text=True)
try:
    line = proc.stdout.readline()
    check("listening" in line, "server ready: " + line.strip())
    tcp_port = int(line.split("tcp=127.0.0.1:")[1].split()[0])

    with FioreClient(sock) as c:
        info = c.call("server.info")
        check(info["name"] == "fiore" and "plan.arm" in info["methods"], "server.info")
        fk = c.call("kin.fk", joints=[0, 1.4, -0.7, 0, 0.87, 1.57])
        check(len(fk["pose"]["position"]) == 3, "kin.fk")
        try:
            c.call("kin.fk", joints=[0, 0, 0])
            check(False, "short joints rejected")
        except FioreError as e:
            check(e.code == -32602 and "params.joints" in e.message, "short joints rejected: " + e.message)
        res = c.batch([("server.health", {}), ("no.such", {})])
        check(res[0]["status"] == "ok" and isinstance(res[1], FioreError) and res[1].code == -32601,
              "batch")
        try:
            c.call("kin.ik", pose={"position": [5, 0, 0]})
            check(False, "unreachable IK is a domain error")
        except FioreError as e:
            check(e.moveit_code == -31, "NO_IK_SOLUTION carries the MoveIt code")

    with FioreClient(tcp_port=tcp_port, token="tok3n") as c:
        check(c.call("server.health")["status"] == "ok", "TCP with token")
    try:
        FioreClient(tcp_port=tcp_port, token="wrong")
        check(False, "wrong token refused")
    except FioreError as e:
        check(e.code == -32001, "wrong token refused")

    # fiore call, the CLI client.
    out = subprocess.run([fiore, "call", "server.health", "{}", "--socket", sock],
                         capture_output=True, text=True, timeout=60)
    check(out.returncode == 0 and '"status": "ok"' in out.stdout, "fiore call server.health")
    out = subprocess.run([fiore, "call", "kin.fk", '{"joints": [1]}', "--socket", sock],
                         capture_output=True, text=True, timeout=60)
    check(out.returncode == 3 and "params.joints" in out.stderr, "fiore call exit code 3 on bad params")

    ex = subprocess.run([sys.executable, os.path.join(client_dir, "example_plan_approach.py"),
                         "--socket", sock], capture_output=True, text=True, timeout=150)
    print(ex.stdout + ex.stderr)
    check(ex.returncode == 0 and "arm plan:" in ex.stdout, "example_plan_approach.py")

    # Missions (mission.start / status / cancel) on a tiny greenhouse, one plant: ~10 s each.
    import json
    spec_path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "coordinator",
                             "mission", "data", "small_world.json")
    with open(spec_path) as f:
        spec = json.load(f)

    def wait_mission(c, mid, limit=90.0):
        end = time.time() + limit
        while time.time() < end:
            st = c.call("mission.status", id=mid)
            if st["finished"]:
                return st
            time.sleep(0.25)
        return c.call("mission.status", id=mid)

    with FioreClient(sock) as c:
        t_m = time.time()
        m1 = c.call("mission.start", spec=spec, max_plants=1, out_dir=os.path.join(tmp, "m1"))
        try:
            c.call("mission.start", spec=spec, out_dir=os.path.join(tmp, "mx"))
            check(False, "second mission.start refused while one runs")
        except FioreError as e:
            check(e.code == -32010 and e.data.get("reason") == "mission_running",
                  "second mission.start refused while one runs: " + e.message)
        st = wait_mission(c, m1["id"])
        res = st.get("result", {})
        check(st["state"] == "finished" and res.get("at_dock") and st["plants"]["done"] == 1
              and st["plants"]["total"] == 1 and os.path.exists(res.get("report_json", "")),
              "mission m1 finished at the dock in %.1f s: %s" % (time.time() - t_m, res))
        # Cancel: a two-plant mission stopped as soon as it runs; it still returns to the dock.
        t_m = time.time()
        m2 = c.call("mission.start", spec=spec, max_plants=2, out_dir=os.path.join(tmp, "m2"))
        while time.time() - t_m < 60 and c.call("mission.status", id=m2["id"])["state"] != "running":
            time.sleep(0.1)
        cs = c.call("mission.cancel", id=m2["id"])
        check(cs["cancel_requested"] and cs["state"] in ("cancelling", "cancelled"),
              "mission.cancel accepted: " + cs["state"])
        st = wait_mission(c, m2["id"])
        res = st.get("result", {})
        check(st["state"] == "cancelled" and res.get("status") == "cancelled"
              and res.get("at_dock") and st["plants"]["done"] < 2,
              "mission m2 cancelled, back at the dock in %.1f s: %s (plants %s)"
              % (time.time() - t_m, res.get("status"), st["plants"]))

    t0 = time.time()
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=30)
    check(rc == 0, "SIGTERM: clean exit (rc %d) in %.2f s" % (rc, time.time() - t0))
    check(not os.path.exists(sock), "socket file removed")
finally:
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    shutil.rmtree(tmp, ignore_errors=True)

sys.exit(1 if failures else 0)
