"""Test-wide settings: every process a test starts keeps DDS on loopback, in its own domain."""
import os
import tempfile

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 80 + 20))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="monopod-roslog-"))
