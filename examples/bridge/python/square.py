#!/usr/bin/env python3
"""The robot bridge's hello world: drive a 30 cm square on the encoders and print them.

    rafsim match examples/bridge/round1.ron --bridge stdio -- python3 examples/bridge/python/square.py

Standard library only. rafsim writes one JSON object a line to our stdin and waits for our
answer on stdout (lock-step); what we print on stderr passes through to the terminal. The
protocol is in docs/formats.md ("The robot bridge").
"""
import json
import math
import sys


def send(message):
    sys.stdout.write(json.dumps(message) + "\n")
    sys.stdout.flush()


def receive():
    line = sys.stdin.readline()
    if not line:  # rafsim closed the link: the run is over
        sys.exit(0)
    return json.loads(line)


hello = receive()
robot = hello["robot"]
send({"type": "hello", "name": "square", "version": "1.0", "subscribe": []})

# Encoder counts per metre of wheel travel.
per_metre = robot["encoder_counts_per_turn"] / (2 * math.pi * robot["wheel_radius"])
side = 0.30 * per_metre                                        # one side, in counts
quarter = (math.pi / 2) * (robot["wheel_base"] / 2) * per_metre  # a wheel's arc in a 90° turn
speed = 0.15                                                   # m/s

legs = []
for _ in range(4):
    legs += [("forward", side), ("turn", quarter)]
leg, start, printed = 0, None, -1.0
while True:
    sense = receive()
    left, right = sense["encoders"]
    if int(sense["time"]) > printed:
        printed = int(sense["time"])
        print(f"square: t={sense['time']:.2f} s encoders {left} {right}", file=sys.stderr)
    if start is None:
        start = (left, right)
    if leg < len(legs):
        kind, length = legs[leg]
        dl, dr = left - start[0], right - start[1]
        travelled = min(dl, dr) if kind == "forward" else min(dl, -dr)
        if travelled >= length:
            leg, start = leg + 1, (left, right)
    if leg == len(legs):
        send({"type": "command", "left": 0, "right": 0, "done": True})
    elif legs[leg][0] == "forward":
        send({"type": "command", "left": speed, "right": speed})
    else:  # clockwise on the spot: the square stays on the field from the start area
        send({"type": "command", "left": speed / 3, "right": -speed / 3})
