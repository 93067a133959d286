"""The FastDDS profile ``monopod launch`` gives its nodes: fast repair of lost samples.

On a loaded machine a reliable sample can miss its first delivery (a receiver starved of CPU
lets its shared-memory port overflow); the writer repairs it on the reader's NACK after its
next heartbeat, and FastDDS's default heartbeat period is 3 s. A lockstep simulator waiting
for its controller or recorder would stall those 3 s (measured: IMU samples 2.5 s late at the
recorder under load), and a realtime controller would act on stale ticks. A 50 ms heartbeat
(and 1 ms response delays) bounds that repair to tens of ms at a negligible cost (one small
submessage per writer every 50 ms).

Only timing settings are given; every QoS policy the ROS code sets (reliability, history,
depth, durability) still comes from the code (rmw_fastrtps applies them over the profile).
"""
from __future__ import annotations

from pathlib import Path

PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
"""The variable this FastDDS reads (the ``FASTDDS_`` spelling is ignored, measured)."""
HEARTBEAT_PERIOD_NS = 50_000_000
RESPONSE_DELAY_NS = 1_000_000

PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="monopod_writer" is_default_profile="true">
    <times>
      <initialHeartbeatDelay><sec>0</sec><nanosec>{RESPONSE_DELAY_NS}</nanosec></initialHeartbeatDelay>
      <heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_PERIOD_NS}</nanosec></heartbeatPeriod>
      <nackResponseDelay><sec>0</sec><nanosec>{RESPONSE_DELAY_NS}</nanosec></nackResponseDelay>
    </times>
  </data_writer>
  <data_reader profile_name="monopod_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>{RESPONSE_DELAY_NS}</nanosec></heartbeatResponseDelay>
    </times>
  </data_reader>
</profiles>
"""


def write_profile(path: str | Path) -> Path:
    """Write :data:`PROFILE` to ``path``; pass it to the nodes as ``$PROFILES_ENV``."""
    path = Path(path)
    path.write_text(PROFILE)
    return path
