"""A 1 kHz control loop as a user would write it around teleadapt's real-time-shaped controller.

Here the "hardware" is the simulated rehabilitation robot pair of Section 5.2; on a real set-up
``read_encoders``, ``read_task_sensor`` and ``write_torques`` talk to the drives and the two controllers
may run on two computers, exchanging ``ctrl.message(state)`` over the network.

    python examples/realtime_loop.py [seconds]
"""

from __future__ import annotations

import sys
import time

import numpy as np

from teleadapt.control.sampled import Measurement
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario
from teleadapt.sim.build import build_sampled, initial_state
from teleadapt.sim.sampled import _rk4  # the simulated hardware: RK4 over one sample


def main(seconds: float = 2.0) -> float:
    sc = load_scenario(builtin_path("rehab_experiment"))
    master, slave, ctrl_m, ctrl_s = build_sampled(sc, "proposed")
    dt = sc.timing.dt
    x0 = initial_state(sc)
    plant = {"m": [master, x0["q_m"], np.zeros(2)], "s": [slave, x0["q_s"], np.zeros(2)]}
    ctrl = {"m": ctrl_m, "s": ctrl_s}

    def read_encoders(tag):  # 20000 counts per revolution
        step = 2 * np.pi / sc.sensors.encoder_counts
        return np.round(plant[tag][1] / step) * step

    def read_task_sensor(tag):
        side, q, _ = plant[tag]
        return side.model.h(q, side.p)

    state = {tag: ctrl[tag].init(read_encoders(tag), read_task_sensor(tag), x0[f"theta_hat_{tag}d"],
                                 x0[f"theta_hat_{tag}k"]) for tag in ("m", "s")}
    inbox = {"m": ctrl_s.message(state["s"]), "s": ctrl_m.message(state["m"])}  # last message received
    step_times = []
    for k in range(round(seconds / dt)):
        t = k * dt
        outbox, tau = {}, {}
        for tag in ("m", "s"):
            tic = time.perf_counter()
            meas = Measurement(q=read_encoders(tag), x=read_task_sensor(tag), x_peer=inbox[tag][0], xd_peer=inbox[tag][1])
            tau[tag] = ctrl[tag].step(t, dt, meas, state[tag])  # the controller's whole work per sample
            step_times.append(time.perf_counter() - tic)
            outbox[tag] = tuple(a.copy() for a in ctrl[tag].message(state[tag]))
        inbox = {"m": outbox["s"], "s": outbox["m"]}
        for tag in ("m", "s"):  # write_torques + one sample of the physical world
            side, q, qd = plant[tag]
            plant[tag][1], plant[tag][2] = _rk4(side, side.friction, t, q, qd, tau[tag], dt)
    err = np.linalg.norm(read_task_sensor("m") - read_task_sensor("s"))
    us = 1e6 * np.array(step_times)
    print(f"after {seconds:g} s: |x_m - x_s| = {err * 1e3:.3f} mm; controller step median {np.median(us):.0f} us, "
          f"99th percentile {np.percentile(us, 99):.0f} us, worst {us.max():.0f} us (Python kernels)")
    return err


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 2.0)
