"""URDF and DH TOML robot files: the shipped 2R, with one thing wrong."""

from __future__ import annotations

from .registry import REPO


def urdf(joints_xml: str, links_xml: str, *, doctype: str = "") -> str:
    return f'<?xml version="1.0"?>\n{doctype}<robot name="corpus">\n{links_xml}{joints_xml}</robot>\n'


def link(
    name: str, mass: str = "1.0", inertia: tuple[str, ...] = ("0.01", "0", "0", "0.01", "0", "0.01")
) -> str:
    ixx, ixy, ixz, iyy, iyz, izz = inertia
    return (
        f'  <link name="{name}">\n    <inertial>\n      <origin xyz="0.1 0 0" rpy="0 0 0"/>\n'
        f'      <mass value="{mass}"/>\n'
        f'      <inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/>\n'
        "    </inertial>\n  </link>\n"
    )


def joint(name: str, parent: str, child: str, jtype: str = "revolute", extra: str = "") -> str:
    return (
        f'  <joint name="{name}" type="{jtype}">\n'
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        '    <origin xyz="0.3 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n'
        '    <limit lower="-3" upper="3" velocity="3" effort="50"/>\n'
        f"{extra}  </joint>\n"
    )


BASE_LINK = '  <link name="base"/>\n'
TWO_LINKS = BASE_LINK + link("link1") + link("link2")
TWO_JOINTS = joint("joint1", "base", "link1") + joint("joint2", "link1", "link2")


def toml_robot(drop: str | None = None, override: dict[str, str] | None = None) -> str:
    """The shipped 2R as a TOML, with one key of joint 2 dropped or overridden."""
    text = (REPO / "sample_data" / "robots" / "planar_2r.toml").read_text(encoding="utf-8")
    head, _, second = text.rpartition("[[joint]]")
    lines = []
    for line in second.splitlines():
        key = line.split("=", 1)[0].strip()
        if key == drop:
            continue
        if override and key in override:
            line = f"{key} = {override[key]}"
        lines.append(line)
    return head + "[[joint]]" + "\n".join(lines) + "\n"
