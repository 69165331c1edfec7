"""Joint samples from bag messages of any type, addressed by dotted field paths.

`sensor_msgs/msg/JointState` has a fast vectorized path (`pipeline/logs/cdr.py`). Everything else
people record joint data in — `control_msgs/msg/JointTrajectoryControllerState`
(``feedback.positions``), Franka's ``FrankaRobotState`` (``measured_joint_state.effort``),
``lbr_fri_idl/msg/LBRState`` (``measured_torque``) — is decoded with the schema stored in the
file, never a built-in definition: these layouts differ between ROS distributions. The decoders
are the generic ones: mcap-ros2-support for MCAP ``ros2msg`` schemas, rosbags for ``ros2idl``,
sqlite3 (.db3) bags and ROS 1 bags.

Each message gives one sample:

- values: the arrays at ``position_field``, ``velocity_field``, ``effort_field``; an empty array
  means "not measured" (as in JointState) and masks that sample's signal; an array whose length
  differs from the joint names is an error naming the field;
- joint names: ``name_field`` when given, else the ``name``/``joint_names`` array next to the
  position field or at the top of the message, else the robot's joints in order (the array
  length must then equal the robot's joint count);
- time: the message's top-level ``header.stamp`` when it has one, else the bag's log time
  (receive time, with transport jitter: a warning says so).

``control_msgs/msg/DynamicJointState`` (ros2_control's ``/dynamic_joint_states``, where e.g. the
UR driver puts motor currents) is addressed by *interface name*: the fields default to the
``position``, ``velocity`` and ``effort`` interfaces and ``--effort-field current`` reads the
``current`` interface (as motor current, unless ``--effort-kind`` says otherwise). A joint
lacking the interface in a message masks that sample.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable, Sequence
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
from dynid.pipeline.errors import LogFormatError
from dynid.pipeline.logs.cdr import JOINTSTATE_TYPE, CdrError, JointStateMessage

DYNAMIC_JOINT_STATE = "control_msgs/msg/DynamicJointState"
CURRENT_INTERFACES = ("current", "motor_current")
"""DynamicJointState interfaces that hold motor current (A), not joint torque."""

_NAME_CANDIDATES = ("name", "joint_names", "names")
_EMPTY = np.zeros(0)


class FieldPathError(CdrError):
    """A field path that the messages do not have, or a field of the wrong shape."""


def _fields_of(obj: Any) -> list[str]:
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return [s for s in slots if not s.startswith("_")]
    dc = getattr(obj, "__dataclass_fields__", None)
    if dc:
        return [k for k in dc if not k.startswith("_")]
    return sorted(k for k in getattr(obj, "__dict__", {}) if not k.startswith("_"))


def resolve(obj: Any, path: str, msgtype: str) -> Any:
    """The value at a dotted `path` of a decoded message; FieldPathError names what exists."""
    cur = obj
    done: list[str] = []
    for part in path.split("."):
        names = _fields_of(cur)
        if part not in names:
            where = ".".join(done) or msgtype
            raise FieldPathError(
                f"{msgtype} has no field {'.'.join([*done, part])!r} "
                f"(fields of {where}: {', '.join(names) or 'none'})"
            )
        cur = getattr(cur, part)
        done.append(part)
    return cur


def has_path(obj: Any, path: str) -> bool:
    try:
        resolve(obj, path, "")
    except FieldPathError:
        return False
    return True


def _floats(value: Any, path: str, msgtype: str) -> np.ndarray:
    if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
        raise FieldPathError(f"field {path!r} of {msgtype} is not an array of numbers")
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise FieldPathError(f"field {path!r} of {msgtype} is not an array of numbers") from None
    return arr


class FieldDecoder:
    """payload → `JointStateMessage` through a message deserializer and field paths.

    Parameters
    ----------
    deserialize : callable bytes → decoded message object
    msgtype : the topic's type (for messages)
    paths : {"position", "velocity", "effort", "name"} → dotted path (any may be missing)
    joint_names : the robot's joints (used when the message has no name array)

    Attributes
    ----------
    stamp_source : "header.stamp" or "log_time" (known after the first message)
    names_from : where the joint names come from (known after the first message)
    """

    def __init__(
        self,
        deserialize: Callable[[bytes], Any],
        msgtype: str,
        paths: dict[str, str],
        joint_names: Sequence[str],
    ) -> None:
        self.deserialize = deserialize
        self.msgtype = msgtype
        self.paths = dict(paths)
        self.joint_names = tuple(joint_names)
        self.dynamic = msgtype == DYNAMIC_JOINT_STATE
        self.stamp_source: str | None = None
        self.names_from: str | None = None
        self._getters: dict[str, Callable[[Any], Any]] = {}
        if not self.dynamic and "position" not in self.paths:
            raise LogFormatError(
                f"messages of type {msgtype} need --position-field PATH",
                hint="Name the joint positions' field, e.g. --position-field feedback.positions",
            )

    def describe(self) -> dict[str, Any]:
        return {
            "msgtype": self.msgtype,
            "fields": dict(self.paths),
            "stamp": self.stamp_source,
            "names": self.names_from,
        }

    def _first(self, obj: Any) -> None:
        """Check the paths on the first message and compile them (a topic has one type)."""
        self._resolve_names(obj)
        self.stamp_source = "header.stamp" if has_path(obj, "header.stamp") else "log_time"
        self._getters = {sig: attrgetter(path) for sig, path in self.paths.items() if sig != "name"}
        if not self.dynamic and self.names_from not in (None, "robot order"):
            self._getters["name"] = attrgetter(self.names_from)

    def _resolve_names(self, obj: Any) -> None:
        if self.dynamic:
            self.names_from = "joint_names"
            return
        for sig in ("position", "velocity", "effort"):
            if sig in self.paths:
                resolve(obj, self.paths[sig], self.msgtype)
        if "name" in self.paths:
            resolve(obj, self.paths["name"], self.msgtype)
            self.names_from = self.paths["name"]
            return
        parent = self.paths["position"].rpartition(".")[0]
        for cand in [f"{parent}.{c}" if parent else c for c in _NAME_CANDIDATES] + list(_NAME_CANDIDATES):
            if has_path(obj, cand):
                self.names_from = cand
                return
        self.names_from = "robot order"

    def __call__(self, payload: bytes) -> JointStateMessage:
        obj = self.deserialize(payload)
        if self.stamp_source is None:
            self._first(obj)
        stamp = 0
        if self.stamp_source == "header.stamp":
            st = obj.header.stamp
            stamp = int(st.sec) * 1_000_000_000 + int(st.nanosec)
        if self.dynamic:
            return self._dynamic(obj, stamp)
        if self.names_from == "robot order":
            names = self.joint_names
        else:
            names = tuple(self._getters["name"](obj))
        out = {}
        for sig in ("position", "velocity", "effort"):
            path = self.paths.get(sig)
            if path is None:
                out[sig] = _EMPTY
                continue
            arr = _floats(self._getters[sig](obj), path, self.msgtype)
            if arr.shape[0] != len(names) and (sig == "position" or arr.shape[0]):
                where = (
                    f"the robot has {len(names)} joints (no joint-name field found; give --name-field PATH)"
                    if self.names_from == "robot order"
                    else f"{self.names_from} has {len(names)} names"
                )
                raise FieldPathError(f"field {path!r} has {arr.shape[0]} values but {where}")
            out[sig] = arr
        return JointStateMessage(stamp, "", names, out["position"], out["velocity"], out["effort"])

    def _dynamic(self, obj: Any, stamp: int) -> JointStateMessage:
        names = tuple(str(n) for n in obj.joint_names)
        values = list(obj.interface_values)
        if len(values) != len(names):
            raise FieldPathError(
                f"{len(values)} interface_values for {len(names)} joint_names in a {self.msgtype}"
            )
        out = {}
        for sig in ("position", "velocity", "effort"):
            iface = self.paths.get(sig, sig)
            arr = np.full(len(names), np.nan)
            for k, iv in enumerate(values):
                ifaces = list(iv.interface_names)
                if iface in ifaces:
                    arr[k] = float(iv.values[ifaces.index(iface)])
            if sig != "position" and np.isnan(arr).all():
                arr = _EMPTY
            out[sig] = arr
        return JointStateMessage(stamp, "", names, out["position"], out["velocity"], out["effort"])


def dynamic_interfaces(config_paths: dict[str, str]) -> dict[str, str]:
    """The interface read for each signal of a DynamicJointState topic."""
    return {sig: config_paths.get(sig, sig) for sig in ("position", "velocity", "effort")}


def uses_fields(msgtype: str, paths: dict[str, str]) -> bool:
    """True when a topic goes through the field-path decoder rather than the JointState path."""
    return bool(paths) or msgtype == DYNAMIC_JOINT_STATE


def effort_is_current(msgtype: str, paths: dict[str, str]) -> bool:
    """A DynamicJointState effort read from a current interface (motor current, A)."""
    return msgtype == DYNAMIC_JOINT_STATE and paths.get("effort", "effort") in CURRENT_INTERFACES


# --------------------------------------------------------------------------- deserializers


def mcap_ros2_deserializer(msgtype: str, schema_data: bytes) -> Callable[[bytes], Any]:
    """mcap-ros2-support's decoder for a `ros2msg` schema (attribute objects, list arrays)."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    # Its parser prints each error to stderr before raising: the caller reports it once.
    with contextlib.redirect_stderr(io.StringIO()):
        fn = DecoderFactory().decoder_for(
            "cdr", Schema(id=1, name=msgtype, encoding="ros2msg", data=schema_data)
        )
    if fn is None:
        raise ValueError("mcap-ros2-support has no decoder for this schema")
    return fn


def rosbags_deserializer(msgtype: str, msgdef: str, fmt: str) -> Callable[[bytes], Any]:
    """rosbags' deserializer for a stored definition (`ros2msg`, `ros2idl` or `ros1msg`)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if msgdef:
        store = get_typestore(Stores.EMPTY)
        store.register(_idl_types(msgdef) if fmt == "ros2idl" else get_types_from_msg(msgdef, msgtype))
    else:  # a .db3 of an old rosbag2 stores no definitions: only the stock types can be read
        store = get_typestore(Stores.ROS1_NOETIC if fmt == "ros1msg" else Stores.ROS2_HUMBLE)
    if msgtype not in store.types:
        raise ValueError(f"the stored definitions do not define {msgtype}")
    if fmt == "ros1msg":
        return lambda payload: store.deserialize_ros1(payload, msgtype)
    return lambda payload: store.deserialize_cdr(payload, msgtype)


def _idl_types(text: str) -> dict[str, Any]:
    """Types of a rosbag2 ``ros2idl`` schema: IDL files, each after a line of 80 '=' and an
    ``IDL: pkg/msg/Type`` line (rosbag2's message_definition_encoding), parsed one by one."""
    from rosbags.typesys import get_types_from_idl

    types: dict[str, Any] = {}
    for section in text.split("=" * 80):
        lines = [ln for ln in section.strip().splitlines() if not ln.startswith("IDL:")]
        if any(ln.strip() for ln in lines):
            types.update(get_types_from_idl("\n".join(lines)))
    return types


def deserializer_for(info: Any, source_kind: str, path: str | Path) -> Callable[[bytes], Any]:
    """The generic deserializer of a channel: mcap-ros2-support for MCAP ros2msg, else rosbags.

    Raises LogFormatError (naming `path`) when the stored definition cannot be used.
    """
    text = info.schema_data.decode("utf-8", "replace")
    try:
        if source_kind == "mcap" and info.schema_encoding == "ros2msg":
            return mcap_ros2_deserializer(info.msgtype, info.schema_data)
        return rosbags_deserializer(info.msgtype, text, info.schema_encoding)
    except Exception as exc:  # both parsers raise their own error types
        first = str(exc).strip().splitlines()
        raise LogFormatError(
            f"the stored {info.msgtype} definition of topic {info.topic} cannot be used "
            f"({type(exc).__name__}{': ' + first[0] if first else ''})",
            path=path,
            hint="The recording's schema record is damaged or of an unsupported kind; re-record or re-copy",
        ) from None


def choose_topic(
    path: str | Path, topics: dict[str, Any], wanted: str | None, paths: dict[str, str]
) -> Any | None:
    """The topic for field paths (None: no field paths and no DynamicJointState chosen, use the
    JointState rules).

    Raises LogFormatError for field paths without `--topic` among several candidates.
    """
    if wanted is not None:
        info = topics.get(wanted)
        if info is not None and uses_fields(info.msgtype, paths):
            return info
        return None
    if not paths:
        js = [t for t, i in topics.items() if i.msgtype == JOINTSTATE_TYPE]
        dynamic = sorted(t for t, i in topics.items() if i.msgtype == DYNAMIC_JOINT_STATE)
        return topics[dynamic[0]] if not js and len(dynamic) == 1 else None
    others = sorted(t for t, i in topics.items() if i.msgtype != JOINTSTATE_TYPE)
    if len(topics) == 1:
        return next(iter(topics.values()))
    listing = ", ".join(f"{t} ({topics[t].msgtype})" for t in sorted(topics)) or "none"
    raise LogFormatError(
        f"field paths need the topic to read them from (topics: {listing})",
        path=path,
        hint=f"Choose one with --topic, e.g. --topic {others[0] if others else sorted(topics)[0]}"
        if topics
        else "Record the topic into the bag",
    )
