"""Robot files dynid must refuse: unsafe XML, impossible joints and inertias, broken TOML.

The robot is the first thing every command reads, so each case names it as the robot of one command.
"""

from __future__ import annotations

from .registry import Case, Corpus, identify
from .robot_files import BASE_LINK, TWO_JOINTS, TWO_LINKS, joint, link, toml_robot, urdf


def add_robot_cases(corpus: Corpus) -> None:
    """The robot-file cases, in manifest order."""
    _urdf_entity_cases(corpus)
    _urdf_joint_cases(corpus)
    _urdf_inertial_cases(corpus)
    _urdf_document_cases(corpus)
    _toml_cases(corpus)
    _encoding_cases(corpus)


def _robot_case(
    corpus: Corpus, cid: str, desc: str, ext: str, text: str, message: list[str], command: str = "trajectory"
) -> None:
    """A case whose robot file `cid.ext` holds `text`, given to `command` (trajectory, ingest or identify)."""
    path = f"{{cases}}/{cid}.{ext}"
    if command == "trajectory":
        args = ["trajectory", path, "-o", "{out}/traj.csv", "--duration", "4"]
    elif command == "ingest":
        args = ["ingest", path, "{cases}/good_log.csv", "-o", "{out}/log.csv"]
    else:
        args = identify("good_log.csv", robot=path)
    corpus.add(Case(cid, "robot", desc, args, message=message, names=f"{cid}.{ext}"), f"{cid}.{ext}", text)


def _urdf_entity_cases(corpus: Corpus) -> None:
    """XML entities: expansion bombs, external and parameter entities."""
    bomb = "".join(f'  <!ENTITY lol{k} "{f"&lol{k - 1};" * 10}">\n' for k in range(1, 10))
    _robot_case(
        corpus,
        "urdf_entity_bomb",
        "billion laughs: nested entity expansion in a URDF",
        "urdf",
        urdf(
            TWO_JOINTS,
            TWO_LINKS.replace('name="base"', 'name="&lol9;"'),
            doctype=f'<!DOCTYPE robot [\n  <!ENTITY lol0 "lol">\n{bomb}]>\n',
        ),
        ["entit"],
        command="ingest",
    )
    _robot_case(
        corpus,
        "urdf_external_entity",
        "an external entity pointing at /etc/passwd",
        "urdf",
        urdf(
            TWO_JOINTS.replace('name="joint1"', 'name="&xxe;"'),
            TWO_LINKS,
            doctype='<!DOCTYPE robot [\n  <!ENTITY xxe SYSTEM "file:///etc/passwd">\n]>\n',
        ),
        ["entit"],
        command="ingest",
    )
    _robot_case(
        corpus,
        "urdf_parameter_entity",
        "an external parameter entity (out-of-band XXE)",
        "urdf",
        urdf(
            TWO_JOINTS,
            TWO_LINKS,
            doctype="<!DOCTYPE robot [\n  <!ENTITY % ext SYSTEM "
            '"http://127.0.0.1:9/evil.dtd">\n  %ext;\n]>\n',
        ),
        ["DTD"],
    )


def _urdf_joint_cases(corpus: Corpus) -> None:
    """Joints dynid cannot model: floating, mimic."""
    _robot_case(
        corpus,
        "urdf_floating_joint",
        "a floating joint",
        "urdf",
        urdf(joint("joint1", "base", "link1", "floating") + joint("joint2", "link1", "link2"), TWO_LINKS),
        ["floating"],
    )
    _robot_case(
        corpus,
        "urdf_mimic_joint",
        "joint2 mimics joint1",
        "urdf",
        urdf(
            joint("joint1", "base", "link1")
            + joint("joint2", "link1", "link2", extra='    <mimic joint="joint1" multiplier="1"/>\n'),
            TWO_LINKS,
        ),
        ["mimic"],
    )


def _urdf_inertial_cases(corpus: Corpus) -> None:
    """Masses and inertias no body has."""
    _robot_case(
        corpus,
        "urdf_zero_mass",
        "a moving link with zero mass",
        "urdf",
        urdf(TWO_JOINTS, BASE_LINK + link("link1") + link("link2", mass="0")),
        ["mass"],
    )
    _robot_case(
        corpus,
        "urdf_negative_mass",
        "a link with mass -1",
        "urdf",
        urdf(TWO_JOINTS, BASE_LINK + link("link1", mass="-1") + link("link2")),
        ["mass"],
    )
    _robot_case(
        corpus,
        "urdf_nan_mass",
        "a link with mass 'nan'",
        "urdf",
        urdf(TWO_JOINTS, BASE_LINK + link("link1") + link("link2", mass="nan")),
        ["mass"],
    )
    _robot_case(
        corpus,
        "urdf_non_positive_inertia",
        "an inertia tensor with a negative moment",
        "urdf",
        urdf(
            TWO_JOINTS,
            BASE_LINK + link("link1", inertia=("0.01", "0", "0", "-0.01", "0", "0.01")) + link("link2"),
        ),
        ["inertia"],
    )


def _urdf_document_cases(corpus: Corpus) -> None:
    """A link off the tree, a repeated joint name, a cut, empty or foreign XML document."""
    _robot_case(
        corpus,
        "urdf_disconnected_link",
        "a link no joint connects to the tree",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS + link("orphan")),
        ["orphan"],
    )
    _robot_case(
        corpus,
        "urdf_duplicate_joint",
        "two joints named joint1",
        "urdf",
        urdf(joint("joint1", "base", "link1") + joint("joint1", "link1", "link2"), TWO_LINKS),
        ["joint1"],
    )
    _robot_case(
        corpus,
        "urdf_malformed",
        "a URDF cut in the middle of a tag",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS)[:300],
        ["xml"],
    )
    _robot_case(corpus, "urdf_empty", "an empty URDF file", "urdf", "", ["xml"])
    _robot_case(
        corpus,
        "urdf_not_robot",
        "an XML file whose root is not <robot>",
        "urdf",
        '<?xml version="1.0"?>\n<launch><node pkg="x" type="y"/></launch>\n',
        ["robot"],
    )


def _toml_cases(corpus: Corpus) -> None:
    """DH TOML files with a key missing, a syntax error, a negative moment, a string mass."""
    _robot_case(
        corpus,
        "toml_missing_field",
        "a DH TOML whose second joint has no mass",
        "toml",
        toml_robot(drop="mass"),
        ["mass"],
    )
    _robot_case(
        corpus,
        "toml_syntax_error",
        "a DH TOML that is not valid TOML",
        "toml",
        toml_robot().replace('name = "joint2"', 'name = "joint2'),
        ["toml"],
        command="identify",
    )
    _robot_case(
        corpus,
        "toml_negative_inertia",
        "a DH TOML with a negative principal moment",
        "toml",
        toml_robot(override={"inertia": "[0.001125, 0.0, 0.0, -0.033896, 0.0, 0.033896]"}),
        ["inertia"],
    )
    _robot_case(
        corpus,
        "toml_string_mass",
        'a DH TOML with mass = "heavy"',
        "toml",
        toml_robot(override={"mass": '"heavy"'}),
        ["mass"],
    )


def _encoding_cases(corpus: Corpus) -> None:
    """XML encodings expat cannot read (found by the fuzzer), an unknown robot extension."""
    _robot_case(
        corpus,
        "urdf_unknown_encoding",
        "an XML declaration naming an unknown encoding (found by the fuzzer)",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS).replace('version="1.0"?>', 'version="1.0" encoding="utf-4"?>'),
        ["encoding"],
    )
    _robot_case(
        corpus,
        "urdf_multibyte_encoding",
        "a URDF declared as shift_jis, which expat cannot read (found by the fuzzer)",
        "urdf",
        urdf(TWO_JOINTS, TWO_LINKS).replace('version="1.0"?>', 'version="1.0" encoding="shift_jis"?>'),
        ["encoding"],
    )
    _robot_case(
        corpus,
        "robot_unknown_extension",
        "a robot file with a .yaml extension",
        "yaml",
        "name: arm\n",
        ["yaml"],
    )
