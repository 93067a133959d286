"""``monopod run ... --foxglove``: a headless run served live to Foxglove as it runs.

The in-process runner has no ROS graph; this builds the messages the graph carries (sensor
topics, ``/clock``, ground truth, the soil truth, stride commands, predicted touchdowns, the
state estimate, ``/diagnostics``, the URDF, ``/tf`` and ``/tf_static``, both marker sets)
from each segment the runner simulates, serializes them to CDR and serves them with
:class:`~monopod_viz.foxglove_live.LiveServer`, paced so that sim time runs at ``speed`` x
real time. Every stamp is sim time. The run's results are unchanged (the hook only reads).

Differences from the graph, by construction (:data:`DIFFERENCES`, printed at start): the
headless controller's state estimate exists only at the ends of segments (each liftoff), so
``/monopod/state_estimate`` comes once a stride and ``/tf``'s odom -> base_link is the *true*
body; ``/diagnostics`` holds one status (the run's progress) per second of sim time; the
footprints switch to the segment's new one at its touchdown.
"""
from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import Point, PointStamped
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from monopod_msgs_py import convert, diagnostics, topics
from monopod_msgs_py.diagnostics import Level, RunClock, Status
from monopod_msgs_py.point_cloud import to_cloud
from monopod_sim import engine, soil_truth
from monopod_viz import description, markers
from monopod_viz.foxglove_live import LiveServer
from monopod_viz.scene import SoilScene
from monopod_viz.tf_stream import Pose, static_tf_message, tf_message

TR = {name: i for i, name in enumerate(engine.TRUTH_FIELDS)}
PACE_EVERY_TICKS = 10     # sleep at most every 10 ms of sim time
NAME = "monopod_run"
SERVED = (topics.FOOT_FORCE, topics.JOINT_STATES, topics.IMU, topics.CLOCK,
          topics.STRIDE_COMMAND, topics.STATE_ESTIMATE, topics.GROUND_TRUTH,
          topics.GROUND_TRUTH_TERRAIN, topics.SIM_TERRAIN, topics.SIM_FOOTPRINTS,
          topics.MARKERS, topics.DIAGNOSTICS, topics.ROBOT_DESCRIPTION, topics.TF,
          topics.TF_STATIC, topics.ROBOT_MARKERS, topics.PREDICTED_TOUCHDOWN)
DIFFERENCES = ("/monopod/state_estimate once a stride (at each liftoff), /tf from the true "
               "body, /diagnostics from the run's progress only")


class _Sender:
    """A publisher-like adapter: :func:`diagnostics.publish` stamps, this sends."""

    def __init__(self, live: "HeadlessLive", topic: topics.Topic) -> None:
        self.live, self.topic = live, topic

    def publish(self, msg) -> None:
        self.live._send(self.topic.name, msg, convert.time_to_ns(msg.header.stamp))


class HeadlessLive:
    """Serves a headless run's segments to Foxglove (pass :meth:`on_segment` to the runner).

    Parameters
    ----------
    server : LiveServer
        Where to send.
    scenario : Scenario
        The run (robot for the URDF, sensor noise for the IMU covariance, rates).
    speed : float
        Sim seconds per wall second (0 = as fast as possible).
    """

    def __init__(self, server: LiveServer, scenario, speed: float = 1.0) -> None:
        self.server = server
        self.sc = scenario
        self.speed = speed
        rate = scenario.sensors.rate_hz
        self._truth_every = max(1, round(rate / topics.TRUTH_RATE_HZ))
        self._marker_every = max(1, round(rate / topics.MARKER_RATE_HZ))
        self._diag_every = max(1, round(rate * diagnostics.DIAGNOSTICS_PERIOD_S))
        noise = scenario.sensors
        self._imu_cov = convert.ImuCovariance(
            accel_variance=(noise.accel_std_mps2 ** 2, 0.0, noise.accel_std_mps2 ** 2),
            gyro_variance=(0.0, noise.gyro_std_radps ** 2, 0.0))
        self._terrain = None
        self._scene: SoilScene | None = None
        self._memory: np.ndarray | None = None      # impact memory at the last segment end
        self._version = None
        self._tick = 0
        self._commands_sent = 0
        self._logged = 0
        self._predicted: list = []
        self._estimate = None
        self._wall0: float | None = None
        self._clock = RunClock(origin_ns=0)
        self._diag = _Sender(self, topics.DIAGNOSTICS)
        self.messages = 0
        self._send(topics.ROBOT_DESCRIPTION.name,
                   String(data=description.urdf(scenario.robot)), 0)
        self._send(topics.TF_STATIC.name, static_tf_message(0), 0)

    def _send(self, name: str, msg, ns: int) -> None:
        self.server.log(name, serialize_message(msg), ns)
        self.messages += 1

    def _pace(self, t: float) -> None:
        if self.speed <= 0:
            return
        if self._wall0 is None:
            self._wall0 = time.monotonic() - t / self.speed
        wait = self._wall0 + t / self.speed - time.monotonic()
        if wait > 0:
            time.sleep(wait)

    def _footprints(self, ns: int, memory: np.ndarray) -> None:
        """Send the touched cells when they changed; update the scene."""
        version = soil_truth.memory_version(memory)
        if version == self._version:
            return
        self._version = version
        cols = soil_truth.footprint_columns(self._terrain, memory)
        self._send(topics.SIM_FOOTPRINTS.name, to_cloud(ns, topics.FRAME_ODOM, cols), ns)
        self._scene.set_footprints(cols)

    def on_segment(self, seg, plant, commands, ctrl) -> None:
        """Runner hook: send every message of one segment, paced."""
        if self._scene is None:
            self._terrain = plant.terrain.copy()
            self._memory = plant.terrain.memory.copy()
            cols = soil_truth.terrain_columns(self._terrain)
            self._send(topics.SIM_TERRAIN.name, to_cloud(0, topics.FRAME_ODOM, cols), 0)
            self._scene = SoilScene(cols)
        before = self._memory
        after = plant.terrain.memory.copy()
        td = seg.events[seg.events[:, 0] == engine.EV_TOUCHDOWN]
        t_touchdown = float(td[0, 1]) if len(td) else np.inf
        if ctrl is not None:
            self._predicted = [Point(x=float(e["predicted_td_x"]),
                                     z=float(e["predicted_td_y"]))
                               for e in ctrl.stride_log if "predicted_td_x" in e][-12:]
        robot = self.sc.robot
        tr = seg.truth
        length = np.hypot(tr[:, TR["x_ft"]] - tr[:, TR["x"]], tr[:, TR["y_ft"]] - tr[:, TR["y"]])
        spring = robot.leg_stiffness_N_per_m * (robot.leg_rest_length_m - length)
        for i, row in enumerate(seg.sensors):
            t = float(row[0])
            ns = convert.seconds_to_ns(t)
            self._clock.observe(ns)
            if self._tick % PACE_EVERY_TICKS == 0:
                self._pace(t)
                self.server.poll()
            for topic, msg in zip(topics.SENSOR_TOPICS, convert.tick_to_msgs(
                    row, (tr[i, TR["tau"]], spring[i]), self._imu_cov)):
                self._send(topic.name, msg, ns)
            self._send(topics.CLOCK.name, convert.clock_msg(t), ns)
            x, y = float(tr[i, TR["x"]]), float(tr[i, TR["y"]])
            if self._tick % self._truth_every == 0:
                self._send(topics.GROUND_TRUTH.name, convert.body_state_to_odometry(
                    t, x, y, float(tr[i, TR["vx"]]), float(tr[i, TR["vy"]])), ns)
                self._send(topics.GROUND_TRUTH_TERRAIN.name,
                           convert.terrain_to_msg(t, float(tr[i, TR["slope"]])), ns)
                self._send(topics.TF.name, tf_message(Pose(ns, x, y, row[3], row[4])), ns)
            if self._tick % self._marker_every == 0:
                self._footprints(ns, before if t < t_touchdown else after)
                foot = (float(tr[i, TR["x_ft"]]), float(tr[i, TR["y_ft"]]))
                self._send(topics.MARKERS.name, self._scene.markers(ns, (x, y), foot), ns)
                self._send(topics.ROBOT_MARKERS.name, markers.robot_markers(
                    ns, float(row[1]), float(row[2]), self._estimate, self._predicted, []),
                    ns)
            if self._tick % self._diag_every == 0:
                diagnostics.publish(self._diag, self._clock, [Status(
                    f"{NAME}: run", Level.OK, f"t = {t:.1f} s (headless)",
                    {"sim_time_s": t, "ticks": self._tick + 1, "strides": len(commands)})])
            self._tick += 1
        for cmd in commands[self._commands_sent:]:
            ns = convert.seconds_to_ns(cmd.t)
            self._send(topics.STRIDE_COMMAND.name, convert.command_to_msg(cmd), ns)
            self._commands_sent += 1
        if ctrl is not None and len(seg.sensors):
            est = ctrl.estimate
            self._estimate = (est.x, est.y)
            self._send(topics.STATE_ESTIMATE.name, convert.estimate_to_odometry(est),
                       convert.seconds_to_ns(est.t))
        log = ctrl.stride_log if ctrl is not None else []
        for entry in log[self._logged:]:
            if "predicted_td_x" in entry:
                self._send_prediction(Point(x=float(entry["predicted_td_x"]),
                                            z=float(entry["predicted_td_y"])),
                                      convert.seconds_to_ns(float(entry["t_decision"])))
        self._logged = len(log)
        self._memory = after

    def _send_prediction(self, point, ns: int) -> None:
        msg = PointStamped(point=point)
        msg.header.stamp = convert.ns_to_time(ns)
        msg.header.frame_id = topics.FRAME_ODOM
        self._send(topics.PREDICTED_TOUCHDOWN.name, msg, ns)


def serve_run(scenario, port: int = 8765, speed: float = 1.0, hold_s: float | None = None,
              host: str = "127.0.0.1"):
    """Run ``scenario`` headless while serving it to Foxglove; the :class:`RunResult`.

    Parameters
    ----------
    scenario : Scenario
        The run.
    port, host : int, str
        Where the WebSocket server listens.
    speed : float
        Sim seconds per wall second (0 = unpaced).
    hold_s : float or None
        Keep serving this long after the run ends (None = until Ctrl-C).
    """
    from monopod_bringup.runner import run
    server = LiveServer(port=port, host=host, topics=[
        (t.name, t.ros_type, t.qos.durability == "transient_local") for t in SERVED])
    print(f"Foxglove: open ws://{host}:{server.port} (Open connection -> Foxglove WebSocket)",
          flush=True)
    print(f"headless view: the graph's topics, but {DIFFERENCES} (monopod launch --foxglove "
          f"serves the graph's own)", flush=True)
    try:
        live = HeadlessLive(server, scenario, speed)
        result = run(scenario, on_segment=live.on_segment)
        print(f"served {live.messages} messages on {len(server.topics)} topics", flush=True)
        end = None if hold_s is None else time.monotonic() + hold_s
        if hold_s is None:
            print("run finished; still serving (Ctrl-C to stop)", flush=True)
        try:
            while end is None or time.monotonic() < end:
                server.poll()
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass
    finally:
        server.close()
    return result
