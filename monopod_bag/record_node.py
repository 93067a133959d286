"""Recorder node: subscribes to contract topics and writes a rosbag2 MCAP bag.

Messages are stored as received (raw CDR, no decoding), with ``log_time`` = the message's
header stamp (sim time on a simulator graph), read straight from the CDR bytes, so that viewers
(Foxglove's timeline, ``ros2 bag play``) show the signals of one instant together; arrays of
stamped messages (``MarkerArray``, ``TFMessage``) use their first element's stamp, messages
without any stamp (``/robot_description``) the newest stamp recorded so far. What arrives
before the run's first sensor tick (stride 1, stamped 0 by the contract: no tick exists yet) is
held and logged at that tick's stamp when it is earlier or unstamped, so that a bag of a driver
on an epoch clock spans its run, not the years since 1970. ``publish_time`` =
the recorder's wall-clock receive time (:mod:`monopod_bag.log_time`). The EventsExecutor cannot
deliver rmw message info, hence no source timestamps.

SIGINT / SIGTERM close the bag properly. After a SIGKILL the file on disk is a valid MCAP file
without summary holding every completed chunk; the chunk open at the kill is lost, at most
``chunk_size`` bytes and, as a stale chunk is written every 20 ms once its first message is
``chunk_duration_s`` (80 ms) old, at most about 100 ms of receive time (the age is measured on
the log-time clock carried on by the wall clock since the newest stamp,
:class:`monopod_bag.log_time.LogClock`).
:func:`monopod_bag.recover` turns the file into a closed bag.
"""
from __future__ import annotations

if __name__ == "__main__":
    # Run as a process: note SIGINT / SIGTERM before the heavy imports (start-up stops cleanly).
    from monopod_msgs_py import stop_signals
    stop_signals.install()

import dataclasses
import sys
import time

from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.parameter import Parameter

from monopod_msgs_py import topics as contract
from monopod_bag import BagError, BagWriter
from monopod_bag.writer import BagDiskFull
from monopod_bag.completeness import StampSequence
from monopod_msgs_py.polled import Handler, PolledSubscriptions
from monopod_msgs_py.rt_sched import set_realtime_priority
from monopod_bag.writer import DEFAULT_CHUNK_DURATION_S, DEFAULT_CHUNK_SIZE
from monopod_msgs_py import files
from monopod_msgs_py.diagnostics import Level, RunClock, Status, ThrottledLog
from monopod_msgs_py.node_main import EXIT_OK, attach_diagnostics, run_node, spin
from monopod_msgs_py.node_params import ParamError, console_main, declare
from monopod_bag import log_time as bag_time


# Ten seconds of ticks: a recorder starved of CPU on a loaded machine fell more than a second
# behind a lockstep simulator and lost the samples its queue could not hold.
_RECORD_DEPTH = 10_000
_PER_TICK = (contract.Direction.SENSOR, contract.Direction.CLOCK)
"""Directions of the topics with a message every tick, taken in batches."""
# Wall-clock period of the stale-chunk check; the timer runs on the system clock also when
# the graph uses sim time (LogClock carries the log-time clock on by the wall clock).
_FLUSH_PERIOD_S = 0.02
PRE_RUN_LIMIT = 10_000
"""Messages held before the first sensor tick at most (a run that never starts)."""
PROGRESS_EVERY_TICKS = 50
"""Recorder progress is published every this many ticks (well inside the simulator's
allowed lead over the recorder, ``max_recorder_lead_ticks``)."""


class BagRecorder(Node):
    """Records a list of contract topics into one bag directory.

    Parameters (ROS)
    ----------------
    output : str
        Bag directory to create ("" = ``monopod_<UTC date-time>`` in the working directory).
    topics : list of str
        Topics to record (default: every topic of the contract, each with its contract QoS).
    chunk_size : int
        MCAP chunk size [bytes]; bounds what a SIGKILL can lose.
    chunk_duration_s : float
        A chunk is written once its messages span this long or its first one is this old
        (checked every 20 ms) [s]; bounds what a SIGKILL can lose in time.
    sensor_rate_hz : float
        Tick rate of the sensor topics: a stamp step beyond one period is a gap, reported
        as it happens (error log) and counted (``missing_ticks``).
    viz_params_file : str
        Run the viz node (:mod:`monopod_viz.node`) in this process, with the ``monopod_viz``
        section of this params file: it reads the sensor messages this node takes, so each
        is delivered to the process once (what ``monopod launch`` does; "" = no viz node).

    Every :data:`PROGRESS_EVERY_TICKS` ticks it publishes on ``/monopod/recorder/progress``
    the stamp up to which every recorded sensor topic is written: a lockstep simulator keeps
    its lead over that stamp below its writers' history, so nothing can be overwritten
    before the recorder has it.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("monopod_recorder", **kwargs)
        output = declare(self, "output", "", "bag directory to create", str)
        names = declare(self, "topics", [t.name for t in contract.ALL_TOPICS],
                        "topics to record (contract topics only)", list,
                        lambda v: len(v) > 0, "(non-empty)")
        chunk_size = declare(self, "chunk_size", DEFAULT_CHUNK_SIZE,
                             "MCAP chunk size in bytes", int, lambda v: v >= 1, ">= 1")
        chunk_duration = declare(self, "chunk_duration_s", DEFAULT_CHUNK_DURATION_S,
                                 "log-time span after which a chunk is written [s]", float,
                                 lambda v: 0 < v <= 3600, "in (0, 3600] s")
        rate = declare(self, "sensor_rate_hz", contract.SENSOR_RATE_HZ,
                       "sensor tick rate, to detect gaps in the stamps [Hz]", float,
                       lambda v: 0 < v <= 1e5, "in (0, 100000] Hz")
        priority = declare(self, "realtime_priority", 0,
                           "SCHED_FIFO priority where permitted (0 = normal scheduling; "
                           "monopod launch sets it in real time)", int,
                           lambda v: 0 <= v <= 99, "in [0, 99]")
        viz_params = declare(self, "viz_params_file", "",
                             "params file of a viz node to run in this process on the sensor "
                             "messages recorded (empty: none)", str)
        self._period_ns = round(1e9 / rate)
        unknown = [n for n in names if n not in contract.BY_NAME]
        if unknown:
            raise BagError(f"cannot record {', '.join(unknown)}: not a contract topic "
                           f"(known: {', '.join(contract.BY_NAME)})")
        # The per-tick topics are taken in batches by the node's loop (polled.py).
        self.polled = PolledSubscriptions(self)
        # Built (its parameters checked) before the bag is made, and before the sensor
        # subscriptions: the driver starts once they are matched.
        self.viz = _host_viz(viz_params, self.polled) if viz_params else None
        viz_handlers = self.viz.sensor_handlers() if self.viz else {}
        output = output or time.strftime("monopod_%Y%m%d-%H%M%S", time.gmtime())
        self.bag = BagWriter(output, chunk_size=chunk_size, chunk_duration_s=chunk_duration)
        self.sequences = {t.name: StampSequence(self._period_ns) for t in contract.SENSOR_TOPICS
                          if t.name in names}
        self._progress_pub = self.create_publisher(
            Time, contract.RECORDER_PROGRESS.name, contract.RECORDER_PROGRESS.qos.profile())
        self._progress_ns = -1
        self.run_clock = RunClock()
        self._log_clock = bag_time.LogClock()
        self._gap_log = ThrottledLog(self.get_logger().error)   # lost ticks, once a second
        # (topic, CDR, stamp or None, receive time) of what arrives before the first sensor
        # tick; None once it came (or when no sensor topic is recorded: nothing to wait for).
        self._pre_run: list[tuple[str, bytes, int | None, int]] | None = \
            [] if self.sequences else None
        # Sensor topics last: the simulator starts once the recorder is on them, and the
        # earlier subscriptions (stride commands above all) have then had time to match.
        for name in sorted(names, key=lambda n: contract.BY_NAME[n].direction
                           is contract.Direction.SENSOR):
            topic = contract.BY_NAME[name]
            self.bag.add_topic(topic.name, topic.ros_type, topic.qos)
            # Same policies as the contract (so they match), but a deeper queue: the recorder
            # must not lose a burst that the controller would have consumed in time.
            qos = dataclasses.replace(topic.qos, depth=max(topic.qos.depth, _RECORD_DEPTH))
            if topic.direction in _PER_TICK:
                handler = self._writer_for(topic.name)
                if topic.name in viz_handlers:
                    handler = _both(handler, viz_handlers.pop(topic.name))
                self.polled.add(topic.msg_class(), topic.name, handler, qos.profile())
            else:
                self.create_subscription(topic.msg_class(), topic.name,
                                         self._writer_for(topic.name), qos.profile(), raw=True)
        for name, handler in viz_handlers.items():      # the viz node's, not recorded
            self.polled.add(contract.BY_NAME[name].msg_class(), name, handler,
                            self.viz.sensor_qos)
        # The open chunk goes to disk once its first message is chunk_duration_s old, even if
        # nothing else arrives: a SIGKILL then loses at most that much (plus one period).
        self._flush_timer = self.create_timer(_FLUSH_PERIOD_S, self._flush_stale)
        if priority:
            # In real time nothing waits for the recorder: starved of CPU for longer than the
            # writers' history (1 s of ticks), its DDS threads would lose ticks.
            self.get_logger().info(f"scheduling: {set_realtime_priority(priority)}")
        self.get_logger().info(f"recording {len(names)} topics to {self.bag.path}")

    poll_period_s = 0.01
    """How often the per-tick topics are taken [s] (:func:`monopod_msgs_py.node_main.spin`):
    nothing waits for the recorder, and every wake-up of a loop costs CPU (measured: ~0.05 of
    a core for a 1 kHz sleep loop on the 2-core machine); its queues hold 10 s of ticks."""

    run_clock: RunClock
    """The run's clock as recorded: the stamp every sensor topic has reached (its
    ``/diagnostics`` stamp, :func:`monopod_msgs_py.node_main.attach_diagnostics`)."""

    def _flush_stale(self) -> None:
        self.bag.flush_stale(self._log_clock.now())
        self._report_progress(every_ticks=1)    # the last ticks of a run, too

    def _writer_for(self, name: str):
        write = self.bag.write
        clock = time.time_ns
        stamp_of = bag_time.stamp_reader(contract.BY_NAME[name].msg_class())
        log_clock = self._log_clock
        sequence = self.sequences.get(name)
        if sequence is None:
            def on_message(data: bytes) -> None:
                wall = clock()
                if self._pre_run is not None:
                    self._hold(name, data, stamp_of(data), wall)
                    return
                write(name, data, log_clock.log_time(stamp_of(data), wall), wall)
            return on_message

        def on_sensor(data: bytes) -> None:
            wall = clock()
            ns = stamp_of(data)
            if self._pre_run is not None:
                self._write_pre_run(ns)
            write(name, data, log_clock.log_time(ns, wall), wall)
            gap = sequence.add(ns)
            if gap:
                self._gap_log.event(name, gap, lambda total: (
                    f"{name}: {total} ticks lost up to t={ns / 1e9:.3f} s (the bag is "
                    f"incomplete)"))
            self._report_progress()
        return on_sensor

    def _hold(self, name: str, data: bytes, stamp_ns: int | None, wall_ns: int) -> None:
        """Keep a message that came before the first sensor tick (bounded: beyond
        :data:`PRE_RUN_LIMIT` they are written at their own stamps)."""
        self._pre_run.append((name, bytes(data), stamp_ns, wall_ns))
        if len(self._pre_run) >= PRE_RUN_LIMIT:
            self._write_pre_run(None)

    def _write_pre_run(self, origin_ns: int | None) -> None:
        """Write the held messages, at ``origin_ns`` (the first tick's stamp) if they are
        stamped earlier or not at all; at their own stamps without one."""
        held, self._pre_run = self._pre_run or [], None
        for name, data, stamp, wall in held:
            if origin_ns is not None and (stamp is None or stamp < origin_ns):
                stamp = origin_ns
            self.bag.write(name, data, self._log_clock.log_time(stamp, wall), wall)

    def _report_progress(self, every_ticks: int = PROGRESS_EVERY_TICKS) -> None:
        """Publish the stamp every sensor topic has reached, if ``every_ticks`` newer."""
        if not self.sequences or any(s.last_ns is None for s in self.sequences.values()):
            return
        reached = min(s.last_ns for s in self.sequences.values())
        if reached - self._progress_ns >= every_ticks * self._period_ns:
            self._progress_ns = reached
            self.run_clock.observe(reached)     # the recorder's view of the run's clock
            self._progress_pub.publish(Time(sec=reached // 1_000_000_000,
                                            nanosec=reached % 1_000_000_000))

    def diagnostics(self) -> list[Status]:
        """This node's health (``/diagnostics`` at 1 Hz): messages written, ticks lost."""
        lost = self.missing_ticks
        return [Status(f"{self.get_name()}: bag", Level.ERROR if lost else Level.OK,
                       f"{lost} sensor ticks lost" if lost else f"recording to {self.bag.path}",
                       {"messages": self.bag.message_count, "sensor_ticks_lost": lost,
                        "recorded_up_to_ns": self._progress_ns})]

    @property
    def missing_ticks(self) -> int:
        """Sensor ticks lost so far, summed over the sensor topics."""
        return sum(s.missing for s in self.sequences.values())

    def close(self) -> None:
        """Finish the bag (summary, metadata record, metadata.yaml); release the viz node."""
        if self.viz is not None:
            self.viz.destroy_node()
            self.viz = None
        if self._pre_run:                       # no sensor tick came: their own stamps
            try:
                self._write_pre_run(None)
            except BagDiskFull:
                pass                            # reported below, from bag.disk_full
        self.bag.close()
        if self.bag.disk_full is not None:
            self.get_logger().error(
                f"{self.bag.disk_full}; stopped recording: " + (
                    f"closed the bag with the {self.bag.message_count} messages written before "
                    f"the disk filled" if self.bag.summary_written else
                    f"the bag holds every chunk written before the disk filled, without its "
                    f"summary (`monopod bag recover {self.bag.path}` adds it)"))
            return
        lost = ", ".join(f"{n} {s.missing}" for n, s in self.sequences.items() if s.missing)
        self.get_logger().info(f"wrote {self.bag.message_count} messages to {self.bag.path}"
                               + (f"; sensor ticks lost: {lost}" if lost else
                                  "; no sensor tick lost"))


def _host_viz(params_file: str, polled: PolledSubscriptions):
    from monopod_viz.node import hosted          # the viz's imports only when it runs here
    viz = hosted(params_file, polled)
    attach_diagnostics(viz)
    return viz


def _both(first: Handler, second: Handler) -> Handler:
    """One handler calling ``first``, then ``second`` with each message."""
    def handler(data: bytes) -> None:
        first(data)
        second(data)
    return handler


def _record(node: BagRecorder, executor) -> int:
    if node.viz is not None:
        executor.add_node(node.viz)
    try:
        spin(node, executor)
        if node.viz is not None:
            node.viz.drain(executor)       # its last transforms and markers into the bag
        return EXIT_OK
    except BagDiskFull:
        return files.EXIT_DISK_FULL        # said by close(), which keeps what fitted


def run(args: list[str] | None, overrides: list[Parameter]) -> int:
    """Run the recorder with ROS arguments ``args`` and parameter ``overrides``; the exit code
    (:data:`monopod_msgs_py.files.EXIT_DISK_FULL` when the disk filled)."""
    return run_node(lambda: BagRecorder(parameter_overrides=overrides), label="error", args=args,
                    body=_record, executor="events", bad_input=(BagError, ParamError),
                    close=BagRecorder.close)


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_record``: ROS arguments only (``--ros-args -p output:=...``)."""
    return console_main(args, "monopod_record", BagRecorder.__doc__ or "", lambda argv: run(argv, []))


if __name__ == "__main__":
    sys.exit(main())
