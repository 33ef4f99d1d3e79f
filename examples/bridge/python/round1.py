#!/usr/bin/env python3
"""A team's program for round 1 over the robot bridge: it localizes from its encoders and the
ArUco markers it detects itself in the camera's frames (OpenCV's Python ArUco module) against
the marker map rafsim's hello gives, asks the factory server which incoming slot holds a part,
and carries that part to the outgoing warehouse.

    rafsim match examples/bridge/round1.ron --bridge stdio -- python3 examples/bridge/python/round1.py

Needs NumPy and OpenCV with its aruco module (Debian: apt-get install python3-opencv, which is
OpenCV 4.6 for /usr/bin/python3). With `--markers rafsim` it uses the built-in detector's
markers instead (no OpenCV). The protocol is in docs/formats.md ("The robot bridge"); what it
prints on stderr passes through to the terminal.

The field's slots are the competition's (the rules' table, as a team would know them); the
markers' poses come from the hello.
"""
import base64
import json
import math
import sys

import numpy as np

USE_OPENCV = "--markers" not in sys.argv or sys.argv[sys.argv.index("--markers") + 1] != "rafsim"
if USE_OPENCV:
    import cv2

INCOMING_X = [-0.695, -0.545, -0.395, -0.245]  # IW1..IW4, y = 0.535
OUTGOING_X = [0.245, 0.395, 0.545, 0.695]      # OW1..OW4, y = -0.535
AISLE_NORTH, AISLE_SOUTH = 0.30, -0.30         # where the robot turns in front of the warehouses
CORRIDOR_Y = 0.33                              # east along it, above machine B


def send(message):
    sys.stdout.write(json.dumps(message) + "\n")
    sys.stdout.flush()


def receive():
    line = sys.stdin.readline()
    if not line:
        sys.exit(0)
    return json.loads(line)


def log(text):
    print(f"round1: {text}", file=sys.stderr, flush=True)


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


hello = receive()
robot, camera = hello["robot"], hello["camera"]
send({"type": "hello", "name": "round1 example", "version": "1.0",
      "subscribe": ["frames"] if USE_OPENCV else ["markers"]})

per_metre = robot["encoder_counts_per_turn"] / (2 * math.pi * robot["wheel_radius"])
base = robot["wheel_base"]
K = np.array([[camera["fx"], 0, camera["cx"]], [0, camera["fy"], camera["cy"]], [0, 0, 1.0]])
dist = np.array(camera["distortion"], dtype=float)
mount = camera["mount"]
world = {m["id"]: (np.array(m["centre"]), np.array(m["rotation"]), m["size"])
         for m in hello["markers"]}
if USE_OPENCV:
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, hello["dictionary"]))
    parameters = cv2.aruco.DetectorParameters_create()


def robot_pose_from(marker_id, rvec, tvec):
    """The robot's (x, y, heading) from one marker's pose in the camera (OpenCV's frames)."""
    if marker_id not in world:
        return None
    t_wm, r_wm, _ = world[marker_id]
    r_cm, _ = cv2.Rodrigues(np.array(rvec, dtype=float)) if USE_OPENCV else (rodrigues(rvec), None)
    r_wc = r_wm @ r_cm.T
    p_wc = t_wm - r_wc @ np.array(tvec, dtype=float).reshape(3)
    axis = r_wc[:, 2]  # the optical axis in the world
    heading = math.atan2(axis[1], axis[0]) - math.radians(mount.get("yaw_deg", 0.0))
    c, s = math.cos(heading), math.sin(heading)
    x = p_wc[0] - mount["forward"] * c + mount.get("left", 0.0) * s
    y = p_wc[1] - mount["forward"] * s - mount.get("left", 0.0) * c
    return x, y, heading, float(np.linalg.norm(tvec))


def rodrigues(rvec):
    v = np.array(rvec, dtype=float)
    angle = np.linalg.norm(v)
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def camera_poses(sense):
    """Robot poses from each marker in this period's new frame (none without one)."""
    found = []
    if USE_OPENCV and "frame" in sense:
        f = sense["frame"]
        image = np.frombuffer(base64.b64decode(f["data"]), np.uint8).reshape(f["height"], f["width"])
        corners, ids, _ = cv2.aruco.detectMarkers(image, dictionary, parameters=parameters)
        if ids is not None:
            for c, i in zip(corners, ids.flatten()):
                if int(i) not in world:
                    continue
                size = world[int(i)][2]
                rvecs, tvecs, _ = cv2.aruco.estimatePoseSingleMarkers([c], size, K, dist)
                found.append((int(i), rvecs[0][0], tvecs[0][0]))
    elif not USE_OPENCV and "markers" in sense:
        found = [(d["id"], d["rvec"], d["tvec"]) for d in sense["markers"]["detections"]]
    poses = [robot_pose_from(i, r, t) for i, r, t in found]
    return [p for p in poses if p and p[3] < 0.9]


class Localizer:
    """Odometry from the encoders, pulled toward the camera's fixes."""

    def __init__(self, x, y, heading):
        self.x, self.y, self.heading = x, y, heading
        self.last = None

    def update(self, sense):
        left, right = sense["encoders"]
        if self.last is not None:
            dl = (left - self.last[0]) / per_metre
            dr = (right - self.last[1]) / per_metre
            ds, dh = (dl + dr) / 2, (dr - dl) / base
            self.x += ds * math.cos(self.heading + dh / 2)
            self.y += ds * math.sin(self.heading + dh / 2)
            self.heading = wrap(self.heading + dh)
        self.last = (left, right)
        fixes = camera_poses(sense)
        if fixes:
            w = [1 / max(p[3], 0.1) for p in fixes]
            x = sum(p[0] * k for p, k in zip(fixes, w)) / sum(w)
            y = sum(p[1] * k for p, k in zip(fixes, w)) / sum(w)
            h = math.atan2(sum(math.sin(p[2]) * k for p, k in zip(fixes, w)),
                           sum(math.cos(p[2]) * k for p, k in zip(fixes, w)))
            gain = 0.5
            self.x += gain * (x - self.x)
            self.y += gain * (y - self.y)
            self.heading = wrap(self.heading + gain * wrap(h - self.heading))
        return len(fixes)


def wheels(v, w):
    return v - w * base / 2, v + w * base / 2


def towards(me, target, speed=0.18):
    """Wheel speeds that drive to `target`: turn on the spot first when far off heading."""
    dx, dy = target[0] - me.x, target[1] - me.y
    distance = math.hypot(dx, dy)
    error = wrap(math.atan2(dy, dx) - me.heading)
    if abs(error) > 0.35:
        return wheels(0.0, math.copysign(min(2.0, 3 * abs(error)), error)), distance
    return wheels(min(speed, 1.5 * distance + 0.03), 3.0 * error), distance


def facing(me, heading):
    error = wrap(heading - me.heading)
    return wheels(0.0, max(-1.5, min(1.5, 3 * error))), abs(error)


def straight(me, heading, x_line, v):
    """Creep at `v` (m/s, negative: back) holding `heading` (north or south), and going
    forward, the line x = x_line."""
    error = wrap(heading - me.heading)
    if v > 0:
        off = x_line - me.x  # east of the robot: steer right facing north, left facing south
        error += max(-0.3, min(0.3, (-4.0 if heading > 0 else 4.0) * off))
    return wheels(v, 2.5 * error)


# Start on the level's start pose: (-0.695, -0.355), facing the incoming warehouse.
me = Localizer(-0.695, -0.355, math.pi / 2)
state, slot, out_slot, timer, printed, magnet = "ask", None, 2, 0, -1.0, False
stuck = None
while True:
    sense = receive()
    fixes = me.update(sense)
    t = sense["time"]
    if int(t) > printed:
        printed = int(t)
        log(f"t={t:.0f} s {state}: ({me.x:.3f}, {me.y:.3f}, {math.degrees(me.heading):.0f}°), "
            f"{fixes} markers, holding {sense['holding']}")
    command = {"type": "command", "left": 0.0, "right": 0.0}
    if state == "ask":
        answer = sense.get("factory")
        if answer and answer != "STOP":
            slot = answer.find("B")
            log(f"the factory server says the incoming warehouse is {answer}: IW{slot + 1}")
            state = "to the incoming aisle" if slot >= 0 else "done"
        else:
            command["factory"] = "IWP"
    if state == "to the incoming aisle":
        (l, r), d = towards(me, (INCOMING_X[slot], AISLE_NORTH))
        command.update(left=l, right=r)
        if d < 0.02:
            state = "face north"
    elif state == "face north":
        (l, r), e = facing(me, math.pi / 2)
        command.update(left=l, right=r)
        if e < 0.03:
            state, timer = "pick", 0
    elif state == "pick":
        magnet = True
        l, r = straight(me, math.pi / 2, INCOMING_X[slot], 0.06)
        command.update(left=l, right=r)
        timer += 1
        if sense["holding"]:
            log(f"holding the part from IW{slot + 1}")
            state = "back out north"
        elif timer > 150:
            log("no part on the magnet: back out and try again")
            magnet, state = False, "retry"
    elif state == "retry":
        l, r = straight(me, math.pi / 2, INCOMING_X[slot], -0.1)
        command.update(left=l, right=r)
        if me.y < AISLE_NORTH - 0.05:
            state = "to the incoming aisle"
    elif state == "back out north":
        l, r = straight(me, math.pi / 2, INCOMING_X[slot], -0.12)
        command.update(left=l, right=r)
        if me.y < CORRIDOR_Y:
            state = "east"
    elif state == "east":
        (l, r), d = towards(me, (OUTGOING_X[out_slot], CORRIDOR_Y))
        command.update(left=l, right=r)
        if d < 0.03:
            state = "south"
    elif state == "south":
        (l, r), d = towards(me, (OUTGOING_X[out_slot], AISLE_SOUTH))
        command.update(left=l, right=r)
        if d < 0.02:
            state = "face south"
    elif state == "face south":
        (l, r), e = facing(me, -math.pi / 2)
        command.update(left=l, right=r)
        if e < 0.03:
            state, stuck = "place", (me.y, 0)
    elif state == "place":
        l, r = straight(me, -math.pi / 2, OUTGOING_X[out_slot], 0.06)
        command.update(left=l, right=r)
        last_y, still = stuck
        still = still + 1 if abs(me.y - last_y) < 0.0005 else 0
        stuck = (me.y, still)
        if me.y < -0.435 or still > 25:
            magnet, state, timer = False, "release", 0
    elif state == "release":
        timer += 1
        if timer > 12:
            log(f"left the part in OW{out_slot + 1}")
            state = "back out south"
    elif state == "back out south":
        l, r = straight(me, -math.pi / 2, OUTGOING_X[out_slot], -0.12)
        command.update(left=l, right=r)
        if me.y > AISLE_SOUTH:
            state = "done"
    if state == "done":
        command["done"] = True
    command["magnet"] = magnet
    send(command)
