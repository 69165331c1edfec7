"""Joint names of a log that differ from the robot file's: ``--joint-map FROM=TO[,...]``.

A real Franka bag names its joints ``fer_joint1..7`` where the Panda URDF says
``panda_joint1..7``; a lab's CSV may say ``pos_shoulder`` for the URDF's ``shoulder_pan_joint``.
Each pair maps a log name (FROM) to a robot joint (TO), either literally (``elbow=joint3``) or
as a pattern with ``{i}`` (1-based) or ``{i0}`` (0-based) as in column patterns
(``fer_joint{i}=panda_joint{i}``). Names no pair matches are the robot's own.

Readers use both directions: a bag's message names are mapped to the robot's (`to_robot`), and a
CSV's column patterns with ``{joint}`` are expanded with the log's spelling of each robot joint
(`to_log`). `IngestConfig.joint_map` holds the pairs, so model.json and sidecars record them.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

_PLACEHOLDER = re.compile(r"\{(i0|i)\}")


def _side_regex(pattern: str) -> re.Pattern[str]:
    parts = _PLACEHOLDER.split(pattern)
    # split with a group alternates literal text and placeholder names.
    body = "".join(re.escape(p) if k % 2 == 0 else f"(?P<{p}>\\d+)" for k, p in enumerate(parts))
    return re.compile(f"^{body}$")


def _fill(pattern: str, match: re.Match[str]) -> str:
    groups = match.groupdict()
    if not groups:
        return pattern  # a literal name
    index = int(groups["i"]) if "i" in groups else int(groups["i0"]) + 1
    return pattern.replace("{i0}", str(index - 1)).replace("{i}", str(index))


def parse_pairs(value: object) -> tuple[str, ...]:
    """``FROM=TO`` items from ``"a=b,c=d"`` or a list of them, each checked.

    Raises
    ------
    ValueError
        An item without one ``=``, an empty side, more than one placeholder on a side, or a
        placeholder on one side only.
    """
    if isinstance(value, str):
        items: Sequence[object] = value.split(",")
    elif isinstance(value, list | tuple):
        items = [part for v in value for part in str(v).split(",")]
    else:
        raise ValueError(f"joint_map must be FROM=TO pairs separated by commas, not {value!r}")
    pairs = []
    for raw in items:
        item = str(raw).strip()
        if not item:
            continue
        sides = [s.strip() for s in item.split("=")]
        if len(sides) != 2 or not all(sides):
            raise ValueError(f"--joint-map {item!r}: write FROM=TO, e.g. fer_joint{{i}}=panda_joint{{i}}")
        counts = [len(_PLACEHOLDER.findall(s)) for s in sides]
        if max(counts) > 1 or counts[0] != counts[1]:
            raise ValueError(
                f"--joint-map {item!r}: use one {{i}} or {{i0}} on both sides, or none (a literal name)"
            )
        pairs.append(f"{sides[0]}={sides[1]}")
    return tuple(pairs)


@dataclass(frozen=True)
class JointMap:
    """Log joint names ↔ robot joint names (see the module docstring).

    Attributes
    ----------
    pairs : tuple of str
        ``FROM=TO`` items as `parse_pairs` returns them; empty: the names are the robot's.
    """

    pairs: tuple[str, ...] = ()

    def _rules(self, *, reverse: bool) -> Iterable[tuple[re.Pattern[str], str]]:
        for pair in self.pairs:
            source, target = pair.split("=")
            if reverse:
                source, target = target, source
            yield _side_regex(source), target

    def _map(self, name: str, *, reverse: bool) -> str:
        for regex, target in self._rules(reverse=reverse):
            match = regex.match(name)
            if match:
                return _fill(target, match)
        return name

    def to_robot(self, log_name: str) -> str:
        """The robot joint a log's name stands for."""
        return self._map(log_name, reverse=False)

    def to_log(self, robot_name: str) -> str:
        """How the log spells a robot joint."""
        return self._map(robot_name, reverse=True)

    def log_names(self, robot_names: Iterable[str]) -> tuple[str, ...]:
        """`to_log` of each robot joint, in order."""
        return tuple(self.to_log(n) for n in robot_names)

    def robot_names(self, log_names: Iterable[str]) -> tuple[str, ...]:
        """`to_robot` of each log name, in order."""
        return tuple(self.to_robot(n) for n in log_names)
