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
