"""margbus for Python: the payloads of docs/ABI.md as ctypes structures, and the services.

Every layout here is docs/ABI.md's (version 1); `check_layout()` asserts the sizes and
offsets at import, so a drift fails loudly instead of garbling samples.
"""

import ctypes
import math
import time

import iceoryx2 as iox2

PAYLOAD_VERSION = "1"
ATTR_PAYLOAD_VERSION = "margbus.payload_version"
ATTR_FRAME = "margbus.frame"
FRAME = "body=FRD,nav=NED,q=body_to_nav,scalar_first"
MARG_SERVICE = "margbus/marg"
ATTITUDE_SERVICE_PREFIX = "margbus/attitude/"
EVENT_SAMPLE = 1
SUBSCRIBER_BUFFER = 2000
MAX_SUBSCRIBERS, MAX_PUBLISHERS, MAX_NODES = 16, 1, 32  # one writer per topic

# MargSample.validity
STREAM_START = 1 << 5
# Attitude.flags
ATTITUDE_VALID = 1 << 18
HEADING_VALID = 1 << 19
TILT_SETTLED = 1 << 20
HEADING_SETTLED = 1 << 21
INPUT_STALE = 1 << 24
STREAM_RESTART = 1 << 25


class MargSample(ctypes.Structure):
    """One MARG sample on margbus/marg (144 bytes). Body FRD, ns CLOCK_MONOTONIC."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_sample_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
        ("period_ns", ctypes.c_uint64),
        ("gyro_rad_s", ctypes.c_double * 3),
        ("specific_force_m_s2", ctypes.c_double * 3),
        ("mag_ut", ctypes.c_double * 3),
        ("truth_q_body_to_ned", ctypes.c_double * 4),
        ("validity", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        """The Rust #[type_name]: iceoryx2 matches on it."""
        return "margbus::MargSample::v1"


class Attitude(ctypes.Structure):
    """One estimate on margbus/attitude/<name> (128 bytes). q body FRD -> NED, scalar first."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("source_seq", ctypes.c_uint64),
        ("t_sample_ns", ctypes.c_uint64),
        ("t_sample_publish_ns", ctypes.c_uint64),
        ("t_receive_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
        ("q_body_to_ned", ctypes.c_double * 4),
        ("rate_rad_s", ctypes.c_double * 3),
        ("flags", ctypes.c_uint32),
        ("compute_ns", ctypes.c_uint32),
        ("estimator", ctypes.c_uint8 * 16),
    ]

    @staticmethod
    def type_name() -> str:
        """The Rust #[type_name]: iceoryx2 matches on it."""
        return "margbus::Attitude::v1"


def check_layout() -> None:
    """docs/ABI.md's sizes and offsets; raises if this module drifted from them."""
    assert ctypes.sizeof(MargSample) == 144 and ctypes.alignment(MargSample) == 8
    assert ctypes.sizeof(Attitude) == 128 and ctypes.alignment(Attitude) == 8
    assert MargSample.validity.offset == 136 and MargSample.truth_q_body_to_ned.offset == 104
    assert Attitude.q_body_to_ned.offset == 48 and Attitude.flags.offset == 104
    assert Attitude.estimator.offset == 112


check_layout()


def now_ns() -> int:
    """CLOCK_MONOTONIC, ns: the clock of every margbus timestamp."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def node(domain: str, name: str):
    """A node in margbus domain `domain` (iceoryx2 prefix mb_<domain>_)."""
    config = iox2.config.global_config()
    config.global_cfg.prefix = iox2.FileName.new(f"mb_{domain}_")
    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(config)
        .create(iox2.ServiceType.Ipc)
    )


def _verifier():
    return (
        iox2.AttributeVerifier.new()
        .require(iox2.AttributeKey.new(ATTR_PAYLOAD_VERSION), iox2.AttributeValue.new(PAYLOAD_VERSION))
        .require(iox2.AttributeKey.new(ATTR_FRAME), iox2.AttributeValue.new(FRAME))
    )


def open_marg(n):
    """margbus/marg (created by the ingest): (pubsub, event) port factories. Refuses a
    service of another payload version."""
    name = iox2.ServiceName.new(MARG_SERVICE)
    pubsub = n.service_builder(name).publish_subscribe(MargSample).open_with_attributes(_verifier())
    event = n.service_builder(name).event().open_with_attributes(_verifier())
    return pubsub, event


def open_attitude(n, estimator: str):
    """margbus/attitude/<estimator> with margbus's settings and attributes."""
    name = iox2.ServiceName.new(ATTITUDE_SERVICE_PREFIX + estimator)
    pubsub = (
        n.service_builder(name)
        .publish_subscribe(Attitude)
        .enable_safe_overflow(True)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .open_or_create_with_attributes(_verifier())
    )
    event = (
        n.service_builder(name)
        .event()
        .max_nodes(MAX_NODES)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_notifiers(MAX_PUBLISHERS)
        .open_or_create_with_attributes(_verifier())
    )
    return pubsub, event


# q_NED->ENU = (0, sqrt(1/2), sqrt(1/2), 0): q_ENU = Q ⊗ q_NED, so q_NED = Q* ⊗ q_ENU
_S = math.sqrt(0.5)


def enu_to_ned(q):
    """Body -> ENU quaternion (w, x, y, z) to body -> NED."""
    w, x, y, z = q
    # (0, -s, -s, 0) ⊗ (w, x, y, z)
    return (
        _S * x + _S * y,
        -_S * w - _S * z,
        -_S * w + _S * z,
        _S * x - _S * y,
    )
