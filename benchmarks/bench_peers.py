"""The same robot in MuJoCo, side by side with this engine, in one run.

MuJoCo model (built here as MJCF text, nothing downloaded): the body a point mass on two
slide joints (x, z: no pitch, paper assumption iv), a hinge hip driven by a motor with the
robot's torque limit, a prismatic leg with the robot's spring and damper (joint stiffness and
damping about the rest length) ending in the foot mass, and MuJoCo's soft contact between a
small foot sphere and the ground plane (``solref`` time constant 4 ms, critically damped, so
a stance on the ~25 ms contact mode of stiff soil is resolved by a few dozen steps at
dt = 1e-4). The motor driver is the robot's: at 1 kHz, the contact rule on the foot's touch
force, then the flight PD servo or the constant stance torque (the contract's
``monopod_msgs_py.driver.hip_torque``), in Python between ``mj_step`` calls, as a user's
controller would run. Both simulators run the same fixed command (gamma_td, tau_s) every
stride on flat stiff ground under Mars gravity for ``DURATION_S``; this engine also runs its
closed loop (estimator and x-MP on, ``crater-mars``).

MuJoCo's contact is linear and its integrator fixed-step, so the two do not produce the same
trajectory; the point is the cost of simulating the same robot with the same 1 kHz driver.
Every figure is the best of ``REPEATS`` (min/median/max of the wall time printed), one core.

Needs ``pip install -r requirements-bench.txt``. Run: ``.venv/bin/python benchmarks/bench_peers.py``
"""
from __future__ import annotations

import os
import statistics
import time

import numpy as np

from monopod_bringup.runner import run
from monopod_msgs_py.contact_rule import ContactThresholds, next_in_contact
from monopod_msgs_py.driver import DriverParams, hip_torque
from monopod_msgs_py.robot import RobotParams
from monopod_sim import scenario

REPEATS = 5
DURATION_S = 30.0
GRAVITY = 3.711
COMMAND = (0.08, -1.0)       # gamma_td [rad], tau_s [N m], every stride
RATE_HZ = 1000.0
MUJOCO_DT = (1e-4, 1e-3)     # resolves the stance / the driver's own period
SPHERE_M = 0.01
TARGET_DT, TARGET_CLOSED = 1e-3, 5.0   # closed loop >= 5x MuJoCo at its driver's own period


def _one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def mjcf(robot: RobotParams, dt: float, height_m: float) -> str:
    """The monopod as MJCF (see the module docstring)."""
    leg = robot.leg_rest_length_m
    return f"""
<mujoco model="monopod">
  <option timestep="{dt}" gravity="0 0 {-GRAVITY}"/>
  <worldbody>
    <geom name="ground" type="plane" size="100 1 0.1" friction="0.6 0 0"
          solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <body name="body" pos="0 0 {height_m}">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{robot.body_mass_kg}" diaginertia="1e-4 1e-4 1e-4"/>
      <body name="leg">
        <joint name="hip" type="hinge" axis="0 -1 0"/>
        <inertial pos="0 0 -0.01" mass="1e-4" diaginertia="1e-8 1e-8 1e-8"/>
        <body name="foot" pos="0 0 {-leg}">
          <joint name="leg" type="slide" axis="0 0 -1" springref="0"
                 stiffness="{robot.leg_stiffness_N_per_m}" damping="{robot.leg_damping_Ns_per_m}"/>
          <geom name="foot" type="sphere" size="{SPHERE_M}" mass="{robot.foot_mass_kg}"
                friction="0.6 0 0" solref="0.004 1" solimp="0.95 0.99 0.001"/>
          <site name="foot" type="sphere" size="{1.5 * SPHERE_M}"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip" ctrllimited="true" ctrlrange="{-robot.torque_limit_Nm} {robot.torque_limit_Nm}"/>
  </actuator>
  <sensor><touch name="foot" site="foot"/></sensor>
</mujoco>"""


def mujoco_run(dt: float) -> tuple[float, int]:
    """Wall time of DURATION_S simulated seconds in MuJoCo at step ``dt``; touchdowns seen."""
    import mujoco
    robot, drv, rule = RobotParams(), DriverParams(), ContactThresholds()
    model = mujoco.MjModel.from_xml_string(mjcf(robot, dt, 0.32 + SPHERE_M))
    data = mujoco.MjData(model)
    data.qvel[0] = 0.6
    hip = model.joint("hip").qposadr[0]
    hip_v = model.joint("hip").dofadr[0]
    substeps = int(round(1.0 / (RATE_HZ * dt)))
    n_ticks = int(round(DURATION_S * RATE_HZ))
    in_contact, touchdowns = False, 0
    t0 = time.perf_counter()
    for _ in range(n_ticks):
        force = float(data.sensordata[0])
        now = next_in_contact(in_contact, force, rule.touchdown_N, rule.liftoff_N)
        touchdowns += int(now and not in_contact)
        in_contact = now
        data.ctrl[0] = hip_torque(in_contact, COMMAND[0], COMMAND[1], float(data.qpos[hip]),
                                  float(data.qvel[hip_v]), drv.kp_Nm_per_rad,
                                  drv.kd_Nms_per_rad, robot.torque_limit_Nm)
        mujoco.mj_step(model, data, substeps)
    return time.perf_counter() - t0, touchdowns


def engine_runs(sc: scenario.Scenario, open_loop: tuple[float, float] | None
                ) -> tuple[list[float], str]:
    """Wall times of the engine's run loop (the runner's ``wall_s``) and what the run did."""
    walls = []
    for _ in range(REPEATS):
        result = run(sc, open_loop=open_loop)
        walls.append(result.wall_s)
    return walls, f"  {result.status}, {len(result.strides)} touchdowns"


def _figures(label: str, walls: list[float], extra: str = "") -> float:
    best = min(walls)
    print(f"  {label:44s} {DURATION_S / best:8.0f}x real time  (wall min {best * 1e3:7.1f} / "
          f"median {statistics.median(walls) * 1e3:7.1f} / max {max(walls) * 1e3:7.1f} ms)"
          f"{extra}")
    return DURATION_S / best


def main() -> None:
    try:
        import mujoco
    except ImportError:
        print("mujoco is not installed: pip install -r requirements-bench.txt")
        return
    _one_core()
    print(f"== same robot, {DURATION_S:.0f} s simulated, 1 kHz driver, one core, best of "
          f"{REPEATS} (load {os.getloadavg()[0]:.1f}; MuJoCo {mujoco.__version__}) ==")
    flat = scenario.load("flat-stiff").replace(gravity=GRAVITY, duration_s=DURATION_S)
    crater = scenario.load("crater-mars").replace(duration_s=DURATION_S)
    for sc, cmd in ((flat, COMMAND), (crater, None)):
        run(sc.replace(duration_s=0.5), open_loop=cmd)      # load the numba cache
    mujoco_run(1e-3)
    rt = {}
    for dt in MUJOCO_DT:
        walls, hops = [], 0
        for _ in range(REPEATS):
            wall, hops = mujoco_run(dt)
            walls.append(wall)
        rt[dt] = _figures(f"MuJoCo dt = {dt:g} s (Python driver)", walls, f"  {hops} touchdowns")
    ours_open = _figures("this engine, open loop, same command", *engine_runs(flat, COMMAND))
    ours_closed = _figures("this engine, closed loop (x-MP), crater-mars",
                           *engine_runs(crater, None))
    for dt in MUJOCO_DT:
        flag = ""
        if dt == TARGET_DT:
            flag = ("  OK" if ours_closed / rt[dt] >= TARGET_CLOSED else
                    f"  closed loop below the {TARGET_CLOSED:.0f}x target")
        print(f"  ratio vs MuJoCo dt = {dt:g}: open loop {ours_open / rt[dt]:6.1f}x, "
              f"closed loop {ours_closed / rt[dt]:6.1f}x{flag}")


if __name__ == "__main__":
    main()
