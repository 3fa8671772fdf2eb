"""Shared fixtures: the path to ../shared (tests using it skip when absent) and a tiny MVNX factory."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REAL = SHARED / "data" / "real"

NS = "http://www.xsens.com/mvn/mvnx"
SEGMENTS = (
    "Pelvis L5 L3 T12 T8 Neck Head RightShoulder RightUpperArm RightForeArm RightHand "
    "LeftShoulder LeftUpperArm LeftForeArm LeftHand RightUpperLeg RightLowerLeg RightFoot "
    "RightToe LeftUpperLeg LeftLowerLeg LeftFoot LeftToe"
).split()
JOINTS = (
    "jL5S1 jL4L3 jL1T12 jT9T8 jT1C7 jC1Head jRightT4Shoulder jRightShoulder jRightElbow "
    "jRightWrist jLeftT4Shoulder jLeftShoulder jLeftElbow jLeftWrist jRightHip jRightKnee "
    "jRightAnkle jRightBallFoot jLeftHip jLeftKnee jLeftAnkle jLeftBallFoot"
).split()
CONTACTS = ("LeftFoot_Heel", "LeftFoot_Toe", "RightFoot_Heel", "RightFoot_Toe")


def real_file(name: str) -> Path:
    """A file of ../shared/data/real, or skip the test when ../shared is absent."""
    path = REAL / name
    if not path.exists():
        pytest.skip(f"{path} not available (../shared is absent)")
    return path


def joint_angle_frames(n: int, seed: int = 0) -> np.ndarray:
    """Deterministic joint angles (n, 22, 3) with walking-like hip and knee flexion."""
    rng = np.random.default_rng(seed)
    ja = np.round(rng.normal(0, 2, size=(n, len(JOINTS), 3)), 6)
    t = np.arange(n) / 60.0
    for side, phase in (("Left", 0.0), ("Right", np.pi)):
        ja[:, JOINTS.index(f"j{side}Hip"), 2] = np.round(15 + 20 * np.sin(2 * np.pi * t + phase), 6)
        ja[:, JOINTS.index(f"j{side}Knee"), 2] = np.round(30 + 30 * np.sin(2 * np.pi * t + phase + 1), 6)
    return ja


def make_mvnx(
    path: Path,
    *,
    n: int = 30,
    version: str = "4",
    rate: float = 60.0,
    contacts: bool = True,
    order: tuple[str, ...] = ("orientation", "position", "velocity", "footContacts", "jointAngle", "centerOfMass"),
    configuration: str = "FullBody",
    joint_angles: np.ndarray | None = None,
    gz: bool = False,
    first_index: int = 0,
    frame_hook=None,
) -> tuple[Path, np.ndarray]:
    """Write a small synthetic MVNX file; returns (path, joint angles written).

    ``version="3"`` writes ``pos_s`` offsets, ``npose``/``tpose`` header frames
    and no foot contacts; ``version="4"`` writes ``pos_b``, ``identity``,
    ``tpose``, ``tpose-isb`` and ``footContactDefinition``.  ``frame_hook(i,
    blocks)`` may edit the per-frame block texts (a dict) to inject faults.
    """
    ja = joint_angle_frames(n) if joint_angles is None else joint_angles
    pos_tag = "pos_b" if version == "4" else "pos_s"
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<mvnx xmlns="{NS}" version="{version}">',
        '<mvn version="2019.0.0" build="test"/>',
        "<comment>synthetic</comment>",
        f'<subject label="synthetic" frameRate="{rate:g}" segmentCount="23" configuration="{configuration}">',
        "<segments>",
    ]
    for i, seg in enumerate(SEGMENTS):
        lines.append(f'<segment label="{seg}" id="{i + 1}"><points>')
        lines.append(f'<point label="p{seg}Origin"><{pos_tag}>0.000000 0.000000 0.000000</{pos_tag}></point>')
        if seg.endswith("UpperLeg"):
            side = seg[: -len("UpperLeg")]
            lines.append(f'<point label="j{side}Knee"><{pos_tag}>0.000000 0.000000 -0.420000</{pos_tag}></point>')
        if seg.endswith("LowerLeg"):
            side = seg[: -len("LowerLeg")]
            lines.append(f'<point label="j{side}Ankle"><{pos_tag}>0.000000 0.000000 -0.410000</{pos_tag}></point>')
        lines.append("</points></segment>")
    lines.append("</segments><joints>")
    for j in JOINTS:
        lines.append(f'<joint label="{j}"><connector1>a/{j}</connector1><connector2>b/{j}</connector2></joint>')
    lines.append("</joints>")
    with_contacts = contacts and version == "4"
    if with_contacts:
        lines.append("<footContactDefinition>")
        lines += [f'<contactDefinition label="{c}" index="{i}"/>' for i, c in enumerate(CONTACTS)]
        lines.append("</footContactDefinition>")
    lines.append('<frames segmentCount="23" jointCount="22">')
    headers = ("identity", "tpose", "tpose-isb") if version == "4" else ("npose", "tpose")
    ident = " ".join(["1.000000 0.000000 0.000000 0.000000"] * 23)
    for k, h in enumerate(headers):
        idx = f' index="{-len(headers) + k}"' if version == "3" else ""
        lines.append(f'<frame time="0"{idx} tc="00:00:00:00" ms="0" type="{h}"><orientation>{ident}</orientation>'
                     f'<position>{" ".join(["0.000000"] * 69)}</position></frame>')
    for i in range(n):
        idx = first_index + i
        pos = np.zeros((23, 3))
        pos[:, 0] = 0.01 * idx
        pos[:, 2] = np.linspace(1.0, 0.0, 23)
        blocks = {
            "orientation": ident,
            "position": " ".join(f"{v:.6f}" for v in pos.ravel()),
            "velocity": " ".join(["0.000000"] * 69),
            "footContacts": " ".join(str((idx + k) % 2) for k in range(4)),
            "jointAngle": " ".join(f"{v:.6f}" for v in ja[i].ravel()),
            "centerOfMass": "0.000000 0.000000 1.000000",
        }
        if frame_hook is not None:
            frame_hook(i, blocks)
        body = "".join(
            f"<{name}>{blocks[name]}</{name}>"
            for name in order
            if name in blocks and blocks[name] is not None and (with_contacts or name != "footContacts")
        )
        lines.append(f'<frame time="{int(idx * 1000 / rate)}" index="{idx}" tc="x" ms="0" type="normal">{body}</frame>')
    lines += ["</frames>", "</subject>", "</mvnx>"]
    data = ("\n".join(lines) + "\n").encode()
    if gz:
        path = path.with_name(path.name + ".gz") if not path.name.endswith(".gz") else path
        path.write_bytes(gzip.compress(data, mtime=0))
    else:
        path.write_bytes(data)
    return path, ja


@pytest.fixture
def mvnx_factory(tmp_path):
    """Call ``mvnx_factory(name, **kwargs)`` to write a synthetic MVNX in a temp dir."""

    def factory(name: str = "trial.mvnx", **kwargs):
        return make_mvnx(tmp_path / name, **kwargs)

    return factory


#: Modules that take longest (a minute or more on 2 cores), collected first: ``pytest -n auto --dist loadfile``
#: (README) hands files to the workers in collection order, so these start at once instead of ending the run alone.
LONGEST_FIRST = ("test_validation.py", "test_demo.py", "test_install.py", "test_simulate.py", "test_patterns.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: every other order kept
