#!/usr/bin/env python3
"""A robot side of walkcal's robot link (docs/robot-link.md), in Python 3, standard library only.

A team copies this file onto its robot and fills in the class `Robot` with its own walk and
vision calls (the places are marked TEAM). As it stands it drives `ToyRobot`, a kinematic robot
that walks a straight taped line with marks every 0.2 m, so the file runs and can be checked:

    python3 robot_side.py --listen 127.0.0.1:7878 --token T
    walkcal robot check tcp://127.0.0.1:7878 --token T

What this file does for the team (the protocol's part, keep it as it is): one JSON object per
line, strict parsing (an unknown field anywhere is `malformed`), the handshake with its refusals
(`bad_token`, `bad_version`, `busy` for a second session), one controlling client at a time (a
reconnect of the same session replaces the old connection), the last answer kept per session (a
repeated id is answered from memory, an older id or a non-ping id 0 is `unexpected`), the
declared limits (`out_of_range`), heartbeats every 0.5 s, and a log on stderr.
"""

import argparse
import json
import math
import socket
import sys
import threading
import time

PROTOCOL_VERSION = 1
MAX_LINE_BYTES = 1 << 20
HEARTBEAT_S = 0.5
CLIENT_TIMEOUT_S = 10.0
MAX_BAD_LINES = 20
MAX_DT_S = 60.0
MODES = ["forward", "lateral", "rotational"]
PARAMS = ["hf_mm", "hb_mm", "hdf_mm", "hdb_mm", "fso_mm", "bso_mm", "ffo_mm", "bfo_mm"]
PARAM_RANGES = [
    ("hf", 70.0, 125.0), ("hb", 70.0, 125.0), ("hdf", 2.0, 40.0), ("hdb", 2.0, 40.0),
    ("fso", -15.0, 40.0), ("bso", -15.0, 40.0), ("ffo", -40.0, 50.0), ("bfo", -50.0, 40.0),
]
SPEED_LIMITS = {"forward": 0.3, "lateral": 0.2, "rotational": 1.5}


class RobotError(Exception):
    """A request the robot cannot do: `kind` is one of bad_params, e_stopped, fell."""

    def __init__(self, kind, message, detail=None):
        super().__init__(message)
        self.kind, self.detail = kind, detail


class ToyRobot:
    """TEAM: replace with your robot. A kinematic robot on a straight line: 16 marks 0.2 m apart
    starting 0.4 m along a 3.8 m line. Time moves only on advance (stepped)."""

    stepped = True
    robot_id = "python-toy"
    ground_truth = False

    def __init__(self):
        self.setup("forward")

    def setup(self, mode):
        """Stand at the start of the layout of `mode`; robot time begins at 0. Returns the mark
        spacing (m; rad for a star)."""
        self.mode, self.t_s, self.x_m, self.dir = mode, 0.0, 0.0, 1.0
        self.speed, self.walking, self.estopped = 0.0, False, False
        self.params = None
        self.next_line_seen, self.next_status, self.turn_until = 0.0, 1.0, None
        return 0.2

    def set_params(self, params):
        """TEAM: send the 8 walk parameters (mm) to your walk engine."""
        for (name, lo, hi), key in zip(PARAM_RANGES, PARAMS):
            if not lo <= params[key] <= hi:
                msg = f"parameter `{name}` = {params[key]} mm is outside its range {lo}..={hi} mm"
                raise RobotError("bad_params", f"robot refused the parameters: {msg}", msg)
        self.params = params

    def walk(self, command):
        """TEAM: start following the line (your line follower), or walk open loop."""
        if self.estopped:
            raise RobotError("e_stopped", "robot is emergency-stopped")
        if command["kind"] == "follow_line":
            self.speed, self.walking = command["speed"], True
        else:
            self.speed, self.walking = command["forward_mps"], True

    def stop(self):
        self.walking = False

    def estop(self):
        self.walking, self.estopped = False, True

    def get_up(self):
        """TEAM: stand up (or ask the operator to) and stand at the start of the layout."""
        self.estopped, self.walking, self.x_m, self.dir = False, False, 0.0, 1.0
        self.t_s += 5.0

    def advance(self, dt_s):
        """Let dt_s of robot time pass; returns the events (dicts as the page lists them)."""
        events, end = [], self.t_s + dt_s
        step = 1.0 / 30.0
        while self.t_s < end - 1e-9:
            h = min(step, end - self.t_s)
            self.t_s += h
            if self.walking and self.turn_until is None:
                before = self.x_m
                self.x_m += self.dir * self.speed * h
                for k in range(16):
                    mark = 0.4 + 0.2 * k
                    if min(before, self.x_m) < mark <= max(before, self.x_m):
                        events.append({"t_s": self.t_s, "kind": {"event": "heading_hold",
                                       "turn_radps": 0.0, "over_s": 0.2 / max(self.speed, 1e-6)}})
                        events.append({"t_s": self.t_s, "kind": {"event": "mark_crossed"}})
                if not 0.0 <= self.x_m <= 3.8:
                    self.x_m = min(max(self.x_m, 0.0), 3.8)
                    self.turn_until = self.t_s + 1.0
                    events.append({"t_s": self.t_s, "kind": {"event": "pass",
                                                             "change": "end_of_line"}})
            elif self.turn_until is not None and self.t_s >= self.turn_until:
                self.turn_until, self.dir = None, -self.dir
                events.append({"t_s": self.t_s, "kind": {"event": "pass", "change": "resumed"}})
            if self.t_s >= self.next_line_seen:
                self.next_line_seen += 1.0 / 6.0
                events.append({"t_s": self.t_s, "kind": {"event": "line_seen",
                                                         "offset_m": 0.0, "angle_rad": 0.0}})
            if self.t_s >= self.next_status:
                self.next_status += 1.0
                events.append({"t_s": self.t_s, "kind": {"event": "status", "battery_frac": 1.0,
                                                         "temperature_c": 35.0}})
        self.t_s = end  # exactly what was asked, not the sum of the steps
        return events


# ---- the protocol: keep as it is ----------------------------------------------------------

class Malformed(Exception):
    pass


def _num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _uint(v):
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _fields(obj, required, optional=()):
    """Checks that `obj` is an object with exactly these fields (each a predicate)."""
    if not isinstance(obj, dict):
        raise Malformed("expected an object")
    for k in obj:
        if k not in required and k not in dict(optional):
            raise Malformed(f"unknown field `{k}`")
    for k, ok in required.items():
        if k not in obj:
            raise Malformed(f"missing field `{k}`")
        if not ok(obj[k]):
            raise Malformed(f"field `{k}` has a wrong value")
    for k, ok in optional:
        if k in obj and obj[k] is not None and not ok(obj[k]):
            raise Malformed(f"field `{k}` has a wrong value")


def _command(c):
    if not isinstance(c, dict) or c.get("kind") not in ("follow_line", "velocity"):
        raise Malformed("command.kind must be follow_line or velocity")
    if c["kind"] == "follow_line":
        _fields(c, {"kind": lambda v: True, "mode": lambda v: v in MODES, "speed": _num})
    else:
        _fields(c, {"kind": lambda v: True, "forward_mps": _num, "lateral_mps": _num,
                    "turn_radps": _num})
    return True


def _params(p):
    _fields(p, {k: _num for k in PARAMS})
    return True


SCHEMAS = {
    "hello": ({"protocol": _uint, "token": lambda v: isinstance(v, str),
               "session": lambda v: isinstance(v, str), "client": lambda v: isinstance(v, str)}, ()),
    "setup": ({"id": _uint, "mode": lambda v: v in MODES},
              (("start", lambda v: isinstance(v, list) and len(v) == 3 and all(map(_num, v))),
               ("seed", _uint))),
    "set_params": ({"id": _uint, "params": _params}, ()),
    "walk": ({"id": _uint, "command": _command}, ()),
    "stop": ({"id": _uint}, ()),
    "estop": ({"id": _uint}, ()),
    "get_up": ({"id": _uint}, ()),
    "advance": ({"id": _uint, "dt_s": _num}, ()),
    "ping": ({"id": _uint}, ()),
}


def parse(line):
    """One client line as a dict, or Malformed."""
    try:
        msg = json.loads(line)
    except ValueError as e:
        raise Malformed(str(e))
    if not isinstance(msg, dict) or msg.get("type") not in SCHEMAS:
        raise Malformed("unknown or missing `type`")
    required, optional = SCHEMAS[msg["type"]]
    _fields(msg, dict(required, type=lambda v: True), optional)
    return msg


def guess_id(line):
    try:
        v = json.loads(line)
        return v.get("id") if isinstance(v, dict) and _uint(v.get("id")) else None
    except ValueError:
        return None


class Server:
    def __init__(self, robot, token):
        self.robot, self.token = robot, token
        self.lock = threading.Lock()
        self.answered = {}
        self.controller = None  # (session, number, socket)
        self.connections = 0

    def log(self, msg):
        stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        try:
            print(f"{stamp} {msg}", file=sys.stderr, flush=True)
        except OSError:
            pass

    def serve(self, listener):
        while True:
            conn, peer = listener.accept()
            threading.Thread(target=self.connection, args=(conn, f"{peer[0]}:{peer[1]}"),
                             daemon=True).start()

    def connection(self, sock, peer):
        sock.settimeout(CLIENT_TIMEOUT_S)
        wlock = threading.Lock()
        reader = sock.makefile("rb")

        def send(obj):
            with wlock:
                sock.sendall((json.dumps(obj, separators=(",", ":")) + "\n").encode())

        def error(id_, code, message, robot_error=None):
            e = {"type": "error", "id": id_, "code": code, "message": message}
            if robot_error:
                e["robot_error"] = robot_error
            return e

        number, session, bad = None, None, 0

        def read_msg():
            """The next well-formed message, or None at the end of the stream; a malformed
            line is answered and counted (too many end the connection)."""
            nonlocal bad
            while True:
                line = reader.readline(MAX_LINE_BYTES + 1)
                if not line:
                    return None
                try:
                    return parse(line)
                except Malformed as e:
                    bad += 1
                    send(error(guess_id(line), "malformed", f"malformed message: {e}"))
                    if bad >= MAX_BAD_LINES:
                        return None

        try:
            while session is None:
                msg = read_msg()
                if msg is None:
                    return
                if msg["type"] != "hello":
                    bad += 1
                    send(error(msg.get("id"), "unexpected", "say hello first"))
                    continue
                if msg["token"] != self.token:
                    self.log(f"refused client {peer}: wrong token")
                    send(error(None, "bad_token", "wrong token: connection refused"))
                    return
                if msg["protocol"] != PROTOCOL_VERSION:
                    self.log(f"refused client {peer}: protocol {msg['protocol']}")
                    send(error(None, "bad_version",
                               f"this robot speaks protocol {PROTOCOL_VERSION}, not {msg['protocol']}"))
                    return
                with self.lock:
                    held = self.controller
                    if held and held[0] != msg["session"]:
                        self.log(f"refused client {peer}: session {held[0]} controls the robot")
                        send(error(None, "busy", f"another client controls this robot "
                                                 f"(session {held[0]}): connection refused"))
                        return
                    if held:
                        try:
                            held[2].shutdown(socket.SHUT_RDWR)
                        except OSError:
                            pass
                    self.connections += 1
                    number = self.connections
                    self.controller = (msg["session"], number, sock)
                session = msg["session"]
                self.log(f"client {peer} opened session {session}: connection {number} controls the robot")
                send({"type": "welcome", "protocol": PROTOCOL_VERSION, "robot_id": self.robot.robot_id,
                      "capabilities": {
                          "modes": MODES,
                          "param_ranges": [{"name": n, "min_mm": lo, "max_mm": hi}
                                           for n, lo, hi in PARAM_RANGES],
                          "stepped": self.robot.stepped, "ground_truth": self.robot.ground_truth,
                          "speed_limits": [{"mode": m, "max": v} for m, v in SPEED_LIMITS.items()],
                          "max_dt_s": MAX_DT_S}})
            done = threading.Event()

            def heartbeats():
                while not done.wait(HEARTBEAT_S):
                    try:
                        send({"type": "heartbeat", "t_s": self.robot.t_s})
                    except OSError:
                        return

            threading.Thread(target=heartbeats, daemon=True).start()
            bad = 0
            try:
                while True:
                    msg = read_msg()
                    if msg is None:
                        self.log(f"client {peer}: disconnected")
                        return
                    with self.lock:
                        answer = self.answer(session, msg, error)
                    send(answer)
            finally:
                done.set()
        except (OSError, socket.timeout) as e:
            self.log(f"client {peer}: connection ended: {e}")
        finally:
            with self.lock:
                if self.controller and self.controller[1] == number:
                    self.controller = None
            try:
                sock.close()
            except OSError:
                pass

    def answer(self, session, msg, error):
        kind, robot = msg["type"], self.robot
        if kind == "hello":
            return error(None, "unexpected", "already said hello")
        id_ = msg["id"]
        if kind == "ping":
            return {"type": "pong", "id": id_, "t_s": robot.t_s}
        if id_ == 0:
            return error(0, "unexpected", "id 0 is for pings only: not done")
        last = self.answered.get(session)
        if last and last[0] == id_:
            return last[1]
        if last and id_ < last[0]:
            return error(id_, "unexpected", f"id {id_} is older than the last answered ({last[0]}): not done")
        reply = None
        if kind == "walk":
            c = msg["command"]
            if c["kind"] == "follow_line":
                top = SPEED_LIMITS[c["mode"]]
                if not 0.0 <= c["speed"] <= top:
                    reply = error(id_, "out_of_range",
                                  f"follow_line speed {c['speed']} is outside 0..={top} for {c['mode']} walking")
            else:
                for name, mode in (("forward_mps", "forward"), ("lateral_mps", "lateral"),
                                   ("turn_radps", "rotational")):
                    if abs(c[name]) > SPEED_LIMITS[mode]:
                        reply = error(id_, "out_of_range", f"velocity {name} {c[name]} is outside "
                                      f"-{SPEED_LIMITS[mode]}..={SPEED_LIMITS[mode]}")
        if kind == "advance" and not 0.0 <= msg["dt_s"] <= MAX_DT_S:
            reply = error(id_, "out_of_range", f"advance dt_s {msg['dt_s']} is outside 0..={MAX_DT_S}")
        if reply is None:
            ok = {"type": "ok", "id": id_}
            try:
                if kind == "setup":
                    ok["mark_spacing"] = robot.setup(msg["mode"])
                elif kind == "set_params":
                    robot.set_params(msg["params"])
                elif kind == "walk":
                    robot.walk(msg["command"])
                elif kind == "stop":
                    robot.stop()
                elif kind == "estop":
                    robot.estop()
                elif kind == "get_up":
                    robot.get_up()
                elif kind == "advance":
                    events = robot.advance(msg["dt_s"])
                    if events:
                        ok["events"] = events
                ok["t_s"] = robot.t_s
                reply = ok
            except RobotError as e:
                re = {"kind": e.kind}
                if e.detail is not None:
                    re["detail"] = e.detail
                reply = error(id_, "robot", str(e), re)
        self.answered[session] = (id_, reply)
        return reply


def main():
    ap = argparse.ArgumentParser(description="A robot side of walkcal's robot link.")
    ap.add_argument("--listen", default="127.0.0.1:7878", help="HOST:PORT (port 0 picks one)")
    ap.add_argument("--token", required=True, help="the token clients must present")
    a = ap.parse_args()
    host, port = a.listen.rsplit(":", 1)
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind((host, int(port)))
    listener.listen(16)
    print(f"robot_side.py: toy robot listening on {host}:{listener.getsockname()[1]}",
          file=sys.stderr, flush=True)
    Server(ToyRobot(), a.token).serve(listener)


if __name__ == "__main__":
    main()
