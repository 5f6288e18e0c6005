"""A 1 kHz control loop as a user would write it around teleadapt's real-time-shaped controller.

Here the "hardware" is the simulated rehabilitation robot pair of Section 5.2 (a
:class:`teleadapt.sim.plant.Plant` per side: its sensors and one sample of the physical world); on a
real set-up ``sense`` and ``write_torques`` talk to the drives, and the two controllers may run on two
computers, exchanging ``ctrl.message(state)`` over the network — here a
:class:`teleadapt.sim.channel.OneSampleChannel` (one sample of transport delay).

    python examples/realtime_loop.py [seconds [scenario]]
"""

from __future__ import annotations

import sys
import time

import numpy as np

import teleadapt as ta


def main(seconds: float = 2.0, scenario: str = "rehab_experiment") -> float:
    sc = ta.resolve_scenario(ta.as_sampled(ta.load_scenario(ta.builtin_scenario(scenario))))  # at 1 kHz
    master, slave, ctrl_m, ctrl_s = ta.build_sampled(sc, "proposed")
    dt = ctrl_m.dt
    tags = ("m", "s")
    plant = {"m": master.plant, "s": slave.plant}
    ctrl = {"m": ctrl_m, "s": ctrl_s}
    side = {"m": sc.master, "s": sc.slave}  # start pose and initial estimates, resolved
    q = {tag: np.array(side[tag].q0) for tag in tags}
    qd = {tag: np.zeros(plant[tag].model.n) for tag in tags}  # the joint count comes from the model
    rng = np.random.default_rng(sc.sensors.seed)  # the sensors' noise
    channel = ta.OneSampleChannel(dt)

    def sense(tag, t):  # read_encoders + read_task_sensor
        x, xd, _ = plant[tag].task(t, q[tag], qd[tag])
        return plant[tag].sense(rng, q[tag], qd[tag], x, xd)

    state = {}
    for tag in tags:  # at rest at the known start pose
        x_start = plant[tag].task(0.0, q[tag], qd[tag])[0]
        state[tag] = ctrl[tag].init(q[tag], x_start, side[tag].theta_hat_d0, side[tag].theta_hat_k0)
        channel.prime(tag, ctrl[tag].message(state[tag]))  # what the peer holds before our first message
    step_times = []
    for k in range(round(seconds / dt)):
        t = k * dt
        tau = {}
        for tag in tags:
            meas = sense(tag, t)
            received = channel.receive(t, tag)
            assert received is not None  # primed above
            tic = time.perf_counter()
            tau[tag], state[tag] = ctrl[tag].step(t, meas, received, state[tag])  # the controller's work
            step_times.append(time.perf_counter() - tic)
            channel.send(t, tag, ctrl[tag].message(state[tag]))
        for tag in tags:  # write_torques + one sample of the physical world
            q[tag], qd[tag] = plant[tag].step(t, q[tag], qd[tag], tau[tag], dt, sc.timing.substeps)
    T = round(seconds / dt) * dt
    err = float(np.linalg.norm(plant["m"].task(T, q["m"], qd["m"])[0] - plant["s"].task(T, q["s"], qd["s"])[0]))
    us = 1e6 * np.array(step_times)
    print(
        f"after {seconds:g} s: |x_m - x_s| = {err * 1e3:.3f} mm; controller step median {np.median(us):.0f} us, "
        f"99th percentile {np.percentile(us, 99):.0f} us, worst {us.max():.0f} us (Python kernels)"
    )
    return err


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 2.0, *sys.argv[2:3])
