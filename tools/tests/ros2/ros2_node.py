"""The Cyclone DDS set-up every ROS 2 test node shares (PyPI cyclonedds, the DDS under ROS 2's
`rmw_cyclonedds_cpp`): DDS on this host's loopback (`CYCLONEDDS_URI`, unless the caller set
one), a participant in a ROS 2 domain, ROS 2's DDS topic names (`rt/...`), the QoS the nodes use
and header stamps. Import it before anything of cyclonedds: the environment must be set first."""

import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
import ros2_types as r  # noqa: E402

os.environ.setdefault("CYCLONEDDS_URI", r.LOOPBACK_CONFIG)

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.internal import InvalidSample  # noqa: E402,F401 (the nodes skip it)
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402,F401


def participant(domain_id):
    """A DDS participant in ROS 2 domain `domain_id` (DDS domain = ROS_DOMAIN_ID)."""
    return DomainParticipant(domain_id)


def reliable(depth):
    """Reliable, keep last `depth`: what a ROS 2 publisher or subscription has by default."""
    return Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(depth))


def best_effort(depth):
    """Best effort, keep last `depth` (rclcpp's SensorDataQoS)."""
    return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(depth))


def reader(dp, topic, typ, qos):
    """A reader of ROS 2 topic `topic` (`/...`, DDS name `rt/...`) of type `typ`."""
    return DataReader(dp, Topic(dp, "rt" + topic, typ), qos=qos)


def writer(dp, topic, typ, qos):
    """A writer on ROS 2 topic `topic` (`/...`, DDS name `rt/...`) of type `typ`."""
    return DataWriter(dp, Topic(dp, "rt" + topic, typ), qos=qos)


def stamp(ns):
    """builtin_interfaces/Time of `ns` nanoseconds."""
    return r.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
