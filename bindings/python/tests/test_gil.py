"""Heavy calls release the GIL: a Python thread keeps counting while they run.

The counter thread sleeps briefly on every step (releasing the GIL) and the switch interval is set
far beyond the call's length, so the main thread is never forced to hand the GIL over: if the
call held it, the counter could not advance at all while it runs.
"""

import sys
import threading
import time

import numpy as np

import slam_rs
from conftest import structured_cloud


def count_during(call):
    state = {"n": 0, "stop": False}

    def counter():
        while not state["stop"]:
            state["n"] += 1
            time.sleep(1e-5)

    old = sys.getswitchinterval()
    thread = threading.Thread(target=counter, daemon=True)
    thread.start()
    try:
        while state["n"] < 10:  # the counter is running
            time.sleep(0.001)
        sys.setswitchinterval(30.0)
        before = state["n"]
        call()
        during = state["n"] - before
    finally:
        sys.setswitchinterval(old)
        state["stop"] = True
        thread.join()
    return during


def test_registration_releases_the_gil():
    pts = structured_cloud(60000, seed=21)
    moved = pts + [0.05, 0.0, 0.02]
    during = count_during(lambda: slam_rs.register(moved, pts, method="gicp", max_correspondence=0.5))
    assert during > 100, f"counter advanced only {during} times during the registration"


def test_holding_the_gil_stops_the_counter():
    # Control: a pure-Python busy loop of similar length holds the GIL (never blocks), so the
    # counter does not advance: the measurement can tell the two cases apart.
    def busy():
        t0 = time.perf_counter()
        x = 0
        while time.perf_counter() - t0 < 0.3:
            x += 1

    assert count_during(busy) <= 2


def test_disparity_releases_the_gil():
    seq = slam_rs.simulate("lateral", frames=1, width=640, height=480)
    f = seq[0]
    matcher = slam_rs.Matcher(num_disparities=128)

    def many():
        for _ in range(5):
            matcher.compute(f.left, f.right)

    assert count_during(many) > 20
    assert np.isfinite(matcher.compute(f.left, f.right)).any()
