"""Client for the fiore JSON-RPC server (docs/PROTOCOL.md), Python standard library only.

    from fiore_client import FioreClient, FioreError
    with FioreClient() as c:                      # default Unix socket
        print(c.call("server.info"))
        c.call("world.load", source="default")
    FioreClient(tcp_port=7000, token="...")      # loopback TCP (authenticates on connect)
"""
import itertools
import json
import os
import socket

__all__ = ["FioreClient", "FioreError", "default_socket_path"]


def default_socket_path():
    """Same rule as the server: $XDG_RUNTIME_DIR/fiore.sock, else /tmp/fiore-<uid>/fiore.sock."""
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg and os.path.isdir(xdg) and os.stat(xdg).st_uid == os.geteuid():
        return os.path.join(xdg, "fiore.sock")
    return "/tmp/fiore-%d/fiore.sock" % os.geteuid()


class FioreError(Exception):
    """A JSON-RPC error response. code: JSON-RPC code; data: the error's data (may hold
    moveit_error_code {val, name} and the offending field)."""

    def __init__(self, code, message, data=None):
        super().__init__("%d: %s" % (code, message))
        self.code = code
        self.message = message
        self.data = data

    @property
    def moveit_code(self):
        if isinstance(self.data, dict) and "moveit_error_code" in self.data:
            return self.data["moveit_error_code"].get("val")
        return None


class FioreClient:
    """One connection; requests are sent one at a time (call) or together (batch)."""

    def __init__(self, socket_path=None, tcp_port=None, token=None, timeout=120.0):
        if tcp_port is not None:
            self._sock = socket.create_connection(("127.0.0.1", int(tcp_port)), timeout=timeout)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        else:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self._sock.settimeout(timeout)
            self._sock.connect(socket_path or default_socket_path())
        self._buf = b""
        self._ids = itertools.count(1)
        if tcp_port is not None:
            if not token:
                raise ValueError("TCP needs the server's token")
            self.call("auth", token=token)

    def close(self):
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _send(self, obj):
        # allow_nan=False: JSON has no NaN; the server would reject it anyway.
        self._sock.sendall(json.dumps(obj, allow_nan=False).encode() + b"\n")

    def _recv(self):
        while b"\n" not in self._buf:
            chunk = self._sock.recv(1 << 16)
            if not chunk:
                raise ConnectionError("server closed the connection")
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return json.loads(line)

    @staticmethod
    def _unwrap(resp):
        if "error" in resp:
            e = resp["error"]
            raise FioreError(e.get("code", 0), e.get("message", ""), e.get("data"))
        return resp["result"]

    def call(self, method, params=None, **kwargs):
        """Calls a method and returns its result; raises FioreError on an error response."""
        p = dict(params or {})
        p.update(kwargs)
        rid = next(self._ids)
        self._send({"jsonrpc": "2.0", "id": rid, "method": method, "params": p})
        while True:
            resp = self._recv()
            if resp.get("id") == rid:
                return self._unwrap(resp)

    def notify(self, method, params=None, **kwargs):
        p = dict(params or {})
        p.update(kwargs)
        self._send({"jsonrpc": "2.0", "method": method, "params": p})

    def batch(self, calls):
        """calls: [(method, params), ...]; returns results (or FioreError objects) in order."""
        ids = [next(self._ids) for _ in calls]
        self._send([{"jsonrpc": "2.0", "id": i, "method": m, "params": p or {}}
                    for i, (m, p) in zip(ids, calls)])
        resp = self._recv()
        by_id = {r.get("id"): r for r in resp}
        out = []
        for i in ids:
            try:
                out.append(self._unwrap(by_id[i]))
            except FioreError as e:
                out.append(e)
        return out
