#!/usr/bin/env python3
"""A second, independent zenoh implementation (PyPI `eclipse-zenoh`) as the sensor
source and mission authority of a `portpilot-onboard run` process: connects to
ENDPOINT in peer mode with multicast scouting off, publishes the SensorFrames of
FRAMES_FILE (concatenated wire messages of FRAME_LEN bytes) on portpilot/VESSEL/sensors
at 10 Hz, each after the Mission of MISSION_FILE (one wire message) on
portpilot/VESSEL/mission (re-sent: the autopilot takes a repeat as the same orders),
collects what arrives on portpilot/VESSEL/cmd, and prints {"sent", "commands": [hex...]}
as JSON.

Usage: zenoh_peer.py ENDPOINT VESSEL FRAMES_FILE FRAME_LEN MISSION_FILE
(pip install eclipse-zenoh)
"""

import json
import sys
import threading
import time

import zenoh


def main():
    endpoint, vessel, path, frame_len = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    mission = open(sys.argv[5], "rb").read()
    data = open(path, "rb").read()
    frames = [data[i:i + frame_len] for i in range(0, len(data), frame_len)]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    session = zenoh.open(conf)
    got = []
    lock = threading.Lock()

    def on_cmd(sample):
        with lock:
            got.append(bytes(sample.payload.to_bytes()))

    sub = session.declare_subscriber(f"portpilot/{vessel}/cmd", on_cmd)
    pub = session.declare_publisher(f"portpilot/{vessel}/sensors")
    orders = session.declare_publisher(f"portpilot/{vessel}/mission")
    sent = 0
    deadline = time.time() + 30
    # Publish until every frame has been answered (the first may precede the route).
    while time.time() < deadline:
        with lock:
            answered = len(got)
        if answered >= len(frames):
            break
        k = answered
        orders.put(mission)
        pub.put(frames[k])
        sent += 1
        time.sleep(0.1)
    time.sleep(0.3)
    with lock:
        out = {"sent": sent, "commands": [g.hex() for g in got]}
    sub.undeclare()
    pub.undeclare()
    orders.undeclare()
    session.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
