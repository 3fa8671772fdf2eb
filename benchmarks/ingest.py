"""Ingest benchmark: gaitcli's streaming MVNX reader against whole-file peers.

Run from the repository root::

    python benchmarks/ingest.py [--size-mb 100] [--keep FILE]

What it does
------------
1. Generates (deterministic seed, vectorised formatting) a synthetic full-body
   MVNX version 4 file shaped like an Xsens MVN 2019 export: 23 segments,
   17 sensors, 22 joints, 4 ergonomic joint angles, ``footContactDefinition``,
   three header frames (``identity``, ``tpose``, ``tpose-isb``) and per normal
   frame every block a real export has (orientation, position, velocity,
   acceleration, angularVelocity, angularAcceleration, footContacts,
   sensorFreeAcceleration, sensorMagneticField, sensorOrientation, jointAngle,
   jointAngleXZY, jointAngleErgo, centerOfMass), 6 decimals.  Labels are the
   real MVN labels; values are synthetic (walking at 0.9 strides/s: hip and
   knee flexion sinusoids, alternating foot contacts).  A second, 25 MB file
   is made for the memory-growth check.
2. Runs every method in its own child process (so peak RSS, ``VmHWM`` of
   the child itself, is per method; wall time is measured inside the child
   around the call only, the page cache is warm):

   a. ``gaitcli.io.read_recording(path)``: what ``gait cycles`` reads (hip and
      knee angles, position and orientation of the 9 leg segments, foot contacts)
   b. the PyPI ``mvnx`` package, ``mvnx.load(path)`` (``xml.etree`` full parse,
      then every modality converted to float arrays)
   c. ``xml.etree.ElementTree.parse`` + jointAngle text of every normal frame
      converted to floats (a whole-file peer doing less work than gaitcli)
   d. bare ``lxml.etree.iterparse(..., tag=frame)`` counting frames and
      clearing elements (the floor for any lxml streaming reader)
   e. ``gait ingest FILE -o out.csv --jobs 1`` end to end (the CLI called in
      the child; the imports it makes on the way, typer's among them, count
      against it), on both files (memory per frame)
   f. the CSV rows of the file's frames table written by pandas' ``to_csv``
      (what ``gait ingest`` did before) and g. by ``gaitcli.ingest.frames_csv``
      (numpy columns; byte-identical, checked), the file read beforehand

   h. ``read_recording`` of an MVN Analyze Excel workbook of about ``--xlsx-mb`` MB (every block of
      the frames in its sheet, written by ``gaitcli.io.mvn_excel_writer``) against the MVNX of the
      same trial (same frames and values, 6 decimals); skipped with ``--no-excel``

   plus a baseline child that only imports numpy, lxml, xml.etree and gaitcli
   (every child imports the same set first, so "net" = peak - baseline).
3. Prints a table (``process s``: the whole child process, interpreter start
   and imports included) and the targets (PASS/FAIL), checks that (a), (b)
   and (c) agree on the hip and knee jointAngle values, and compares the RSS
   growth of (a) and (e) between the 25 MB and the big file with the size of
   the arrays (a) keeps.

Nothing is written into the repository; the generated files live in a
temporary directory unless ``--keep FILE`` names where to keep the big one.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
try:  # make gaitcli importable when run from a source checkout
    import gaitcli  # noqa: F401
except ImportError:
    sys.path.insert(0, str(REPO))

NS = "http://www.xsens.com/mvn/mvnx"
FRAME_TAG = "{" + NS + "}frame"

# --------------------------------------------------------------------------
# MVN 2019 full-body layout (labels as exported by Xsens MVN)
# --------------------------------------------------------------------------

SEGMENTS = (
    "Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head",
    "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
    "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToe",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToe",
)
SENSORS = (
    "Pelvis", "T8", "Head", "RightShoulder", "RightUpperArm", "RightForeArm", "RightHand",
    "LeftShoulder", "LeftUpperArm", "LeftForeArm", "LeftHand",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "LeftUpperLeg", "LeftLowerLeg", "LeftFoot",
)
# joint label -> (parent segment, child segment); connectors are "<segment>/<joint>"
JOINTS = (
    ("jL5S1", "Pelvis", "L5"), ("jL4L3", "L5", "L3"), ("jL1T12", "L3", "T12"),
    ("jT9T8", "T12", "T8"), ("jT1C7", "T8", "Neck"), ("jC1Head", "Neck", "Head"),
    ("jRightT4Shoulder", "T8", "RightShoulder"), ("jRightShoulder", "RightShoulder", "RightUpperArm"),
    ("jRightElbow", "RightUpperArm", "RightForeArm"), ("jRightWrist", "RightForeArm", "RightHand"),
    ("jLeftT4Shoulder", "T8", "LeftShoulder"), ("jLeftShoulder", "LeftShoulder", "LeftUpperArm"),
    ("jLeftElbow", "LeftUpperArm", "LeftForeArm"), ("jLeftWrist", "LeftForeArm", "LeftHand"),
    ("jRightHip", "Pelvis", "RightUpperLeg"), ("jRightKnee", "RightUpperLeg", "RightLowerLeg"),
    ("jRightAnkle", "RightLowerLeg", "RightFoot"), ("jRightBallFoot", "RightFoot", "RightToe"),
    ("jLeftHip", "Pelvis", "LeftUpperLeg"), ("jLeftKnee", "LeftUpperLeg", "LeftLowerLeg"),
    ("jLeftAnkle", "LeftLowerLeg", "LeftFoot"), ("jLeftBallFoot", "LeftFoot", "LeftToe"),
)
ERGO = (
    ("T8_Head", "T8", "Head"), ("T8_LeftUpperArm", "T8", "LeftUpperArm"),
    ("T8_RightUpperArm", "T8", "RightUpperArm"), ("Pelvis_T8", "Pelvis", "T8"),
)
CONTACTS = ("LeftFoot_Heel", "LeftFoot_Toe", "RightFoot_Heel", "RightFoot_Toe")
# anatomical landmarks per segment (in addition to the joint points)
LANDMARKS = {
    "Pelvis": ("pHipOrigin", "pRightSIPS", "pLeftSIPS", "pRightASI", "pLeftASI", "pRightCSI",
               "pLeftCSI", "pRightIschialTub", "pLeftIschialTub", "pSacrum", "pCentralButtock"),
    "L5": ("pL5SpinalProcess",), "L3": ("pL3SpinalProcess",), "T12": ("pT12SpinalProcess",),
    "T8": ("pC7SpinalProcess", "pPX", "pIJ", "pT4SpinalProcess", "pT8SpinalProcess"),
    "Neck": ("pC7SpinalProcess", "pT4SpinalProcess"),
    "Head": ("pTopOfHead", "pRightAuricularis", "pLeftAuricularis", "pBackOfHead"),
    "RightShoulder": ("pIJ", "pRightAcromion"), "LeftShoulder": ("pIJ", "pLeftAcromion"),
    "RightUpperArm": ("pRightArmLatEpicondyle", "pRightArmMedEpicondyle"),
    "LeftUpperArm": ("pLeftArmLatEpicondyle", "pLeftArmMedEpicondyle"),
    "RightForeArm": ("pRightUlnarStyloid", "pRightRadialStyloid", "pRightOlecranon"),
    "LeftForeArm": ("pLeftUlnarStyloid", "pLeftRadialStyloid", "pLeftOlecranon"),
    "RightHand": ("pRightTopOfHand",), "LeftHand": ("pLeftTopOfHand",),
    "RightUpperLeg": ("pRightGreaterTrochanter", "pRightPatella"),
    "LeftUpperLeg": ("pLeftGreaterTrochanter", "pLeftPatella"),
    "RightLowerLeg": ("pRightKneeLatEpicondyle", "pRightKneeMedEpicondyle", "pRightLatMalleolus",
                      "pRightMedMalleolus", "pRightTibialTub"),
    "LeftLowerLeg": ("pLeftKneeLatEpicondyle", "pLeftKneeMedEpicondyle", "pLeftLatMalleolus",
                     "pLeftMedMalleolus", "pLeftTibialTub"),
    "RightFoot": ("pRightHeelFoot", "pRightFirstMetatarsal", "pRightFifthMetatarsal",
                  "pRightPivotFoot", "pRightHeelCenter", "pRightTopOfFoot"),
    "LeftFoot": ("pLeftHeelFoot", "pLeftFirstMetatarsal", "pLeftFifthMetatarsal",
                 "pLeftPivotFoot", "pLeftHeelCenter", "pLeftTopOfFoot"),
    "RightToe": ("pRightToe",), "LeftToe": ("pLeftToe",),
}
#: standing height of each segment origin (m), for plausible positions
SEG_HEIGHT_M = {
    "Pelvis": 0.95, "L5": 1.06, "L3": 1.15, "T12": 1.24, "T8": 1.32, "Neck": 1.45, "Head": 1.54,
    "RightShoulder": 1.40, "RightUpperArm": 1.40, "RightForeArm": 1.12, "RightHand": 0.86,
    "LeftShoulder": 1.40, "LeftUpperArm": 1.40, "LeftForeArm": 1.12, "LeftHand": 0.86,
    "RightUpperLeg": 0.95, "RightLowerLeg": 0.52, "RightFoot": 0.08, "RightToe": 0.03,
    "LeftUpperLeg": 0.95, "LeftLowerLeg": 0.52, "LeftFoot": 0.08, "LeftToe": 0.03,
}
RATE_HZ = 60
STRIDE_HZ = 0.9
# (name, width) of every per-frame block, in MVN 2019 export order
N_SEG, N_SEN, N_JNT = len(SEGMENTS), len(SENSORS), len(JOINTS)
BLOCKS = (
    ("orientation", 4 * N_SEG), ("position", 3 * N_SEG), ("velocity", 3 * N_SEG),
    ("acceleration", 3 * N_SEG), ("angularVelocity", 3 * N_SEG),
    ("angularAcceleration", 3 * N_SEG), ("footContacts", len(CONTACTS)),
    ("sensorFreeAcceleration", 3 * N_SEN), ("sensorMagneticField", 3 * N_SEN),
    ("sensorOrientation", 4 * N_SEN), ("jointAngle", 3 * N_JNT), ("jointAngleXZY", 3 * N_JNT),
    ("jointAngleErgo", 3 * len(ERGO)), ("centerOfMass", 3),
)
FRAME_WIDTH = sum(w for _, w in BLOCKS)
#: jointAngle values of the hip and knee joints, in file order (what gaitcli keeps)
LEG_COLUMNS = [3 * i + k for i, (label, _, _) in enumerate(JOINTS)
               if label in ("jRightHip", "jRightKnee", "jLeftHip", "jLeftKnee") for k in range(3)]


# --------------------------------------------------------------------------
# Generator
# --------------------------------------------------------------------------

def _header(n_normal_frames: int, np) -> str:
    rng = np.random.default_rng(1234)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>\n',
        "<!-- Uncomment this part to use the DTD. This is disabled by default because some "
        "applications (ie Microsoft Excel) refuse to load XML files with a DTD definion.\n"
        '<!DOCTYPE mvnx SYSTEM "http://www.xsens.com/mvn/mvnx/schema.dtd">\n-->\n',
        '<mvnx xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xmlns="%s" '
        'xsi:schemaLocation="%s %s/schema.xsd" version="4">\n' % (NS, NS, NS),
        '\t<mvn version="2019.0.0" build="Version 2019.0.0. Build 1234. Date 2019-01-01 00:00. '
        'Revision 00000."/>\n',
        "\t<comment></comment>\n",
        '\t<subject label="Synthetic walker" torsoColor="#ea6852" frameRate="%d" segmentCount="%d" '
        'recDate="Tue Jan 01 10:00:00.000 2019" originalFilename="C:\\Users\\bench\\Documents\\'
        'synthetic-001.mvn" configuration="FullBody" userScenario="singleLevel">\n' % (RATE_HZ, N_SEG),
        "\t\t<comment></comment>\n\t\t<segments>\n",
    ]
    points: dict[str, list[str]] = {s: [] for s in SEGMENTS}
    for label, parent, child in JOINTS:
        points[child].append(label)
        points[parent].append(label)
    for i, seg in enumerate(SEGMENTS):
        labels = []
        first = ["pHipOrigin"] if seg == "Pelvis" else []
        for p in [*first, *points[seg], *LANDMARKS.get(seg, ())]:
            if p not in labels:
                labels.append(p)
        out.append('\t\t\t<segment label="%s" id="%d">\n\t\t\t\t<points>\n' % (seg, i + 1))
        for j, p in enumerate(labels):
            xyz = np.zeros(3) if j == 0 else rng.uniform(-0.15, 0.15, 3)
            out.append('\t\t\t\t\t<point label="%s">\n\t\t\t\t\t\t<pos_b>%.6f %.6f %.6f</pos_b>\n'
                       "\t\t\t\t\t</point>\n" % (p, *xyz))
        out.append("\t\t\t\t</points>\n\t\t\t</segment>\n")
    out.append("\t\t</segments>\n\t\t<sensors>\n")
    out += ['\t\t\t<sensor label="%s"/>\n' % s for s in SENSORS]
    out.append("\t\t</sensors>\n\t\t<joints>\n")
    for label, parent, child in JOINTS:
        out.append('\t\t\t<joint label="%s">\n\t\t\t\t<connector1>%s/%s</connector1>\n'
                   "\t\t\t\t<connector2>%s/%s</connector2>\n\t\t\t</joint>\n"
                   % (label, parent, label, child, label))
    out.append("\t\t</joints>\n\t\t<ergonomicJointAngles>\n")
    for i, (label, parent, child) in enumerate(ERGO):
        out.append('\t\t\t<ergonomicJointAngle label="%s" index="%d" parentSegment="%s" '
                   'childSegment="%s"/>\n' % (label, i, parent, child))
    out.append("\t\t</ergonomicJointAngles>\n\t\t<footContactDefinition>\n")
    out += ['\t\t\t<contactDefinition label="%s" index="%d"/>\n' % (c, i) for i, c in enumerate(CONTACTS)]
    out.append("\t\t</footContactDefinition>\n")
    out.append('\t\t<frames segmentCount="%d" sensorCount="%d" jointCount="%d">\n' % (N_SEG, N_SEN, N_JNT))
    # header frames: orientation + position only, as in real exports
    ident_q = np.tile([1.0, 0.0, 0.0, 0.0], N_SEG)
    tpose_p = np.column_stack([rng.uniform(-0.05, 0.05, N_SEG), rng.uniform(-0.6, 0.6, N_SEG),
                               rng.uniform(0.0, 1.5, N_SEG)]).ravel()
    tpose_q = ident_q + np.r_[np.zeros(1), rng.normal(0, 0.03, 4 * N_SEG - 1)]
    tpose_q = (tpose_q.reshape(-1, 4) / np.linalg.norm(tpose_q.reshape(-1, 4), axis=1)[:, None]).ravel()
    fmt = lambda a: " ".join("%.6f" % v for v in a)  # noqa: E731
    for kind, q in (("identity", ident_q), ("tpose", tpose_q), ("tpose-isb", tpose_q)):
        out.append('\t\t\t<frame time="0" tc="10:00:00:00" ms="1546336800000" type="%s">\n'
                   "\t\t\t\t<orientation>%s</orientation>\n\t\t\t\t<position>%s</position>\n"
                   "\t\t\t</frame>\n" % (kind, fmt(q), fmt(tpose_p)))
    return "".join(out)


_FOOTER = '\t\t</frames>\n\t</subject>\n\t<securityCode code="0badc0de"/>\n</mvnx>\n'


def _frame_template() -> str:
    parts = ['\t\t\t<frame time="%d" index="%d" tc="%s" ms="%d" type="normal">\n']
    for name, width in BLOCKS:
        item = "%d" if name == "footContacts" else "%.6f"
        parts.append("\t\t\t\t<%s>%s</%s>\n" % (name, " ".join([item] * width), name))
    parts.append("\t\t\t</frame>\n")
    return "".join(parts)


def _quat(rotvec, np):
    """(..., 3) rotation vectors -> (..., 4) unit quaternions (w, x, y, z)."""
    ang = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    axis = np.divide(rotvec, ang, out=np.zeros_like(rotvec), where=ang > 0)
    return np.concatenate([np.cos(ang / 2), np.sin(ang / 2) * axis], axis=-1)


def _frame_values(i0: int, n: int, rng, np) -> tuple:
    """Values of normal frames i0 .. i0+n-1 as (n, FRAME_WIDTH) plus attribute columns."""
    idx = np.arange(i0, i0 + n)
    t = idx / RATE_HZ
    ph = 2 * np.pi * STRIDE_HZ * t  # gait phase, right side; left is ph + pi
    col = lambda a: a[:, None]  # noqa: E731
    seg_k = np.arange(N_SEG)[None, :]
    # orientations: small sinusoidal rotations, per-segment phase offsets
    rv = 0.15 * np.stack([np.sin(col(ph) + 0.3 * seg_k), 0.5 * np.sin(2 * col(ph) + 0.7 * seg_k),
                          0.3 * np.cos(col(ph) + 0.2 * seg_k)], axis=-1)
    rv += rng.normal(0, 0.002, rv.shape)
    ori = _quat(rv, np).reshape(n, -1)
    # positions: pelvis walks along x at 1.2 m/s, segments at fixed offsets + sway
    base = np.array([SEG_HEIGHT_M[s] for s in SEGMENTS])[None, :]
    side = np.where(np.array(["Left" in s for s in SEGMENTS]), 0.1, -0.1)[None, :]
    side = np.where(np.array([s in ("Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head") for s in SEGMENTS]),
                    0.0, side)
    px = 1.2 * col(t) + 0.05 * np.sin(col(ph) + seg_k)
    py = side + 0.02 * np.sin(col(ph) / 2 + seg_k)
    pz = base + 0.02 * np.sin(2 * col(ph) + seg_k)
    pos = np.stack([px, py, pz], axis=-1)
    w = 2 * np.pi * STRIDE_HZ
    vel = np.stack([1.2 + 0.05 * w * np.cos(col(ph) + seg_k), 0.01 * w * np.cos(col(ph) / 2 + seg_k),
                    0.04 * w * np.cos(2 * col(ph) + seg_k)], axis=-1)
    acc = np.stack([-0.05 * w * w * np.sin(col(ph) + seg_k), -0.005 * w * w * np.sin(col(ph) / 2 + seg_k),
                    -0.08 * w * w * np.sin(2 * col(ph) + seg_k)], axis=-1) + rng.normal(0, 0.05, pos.shape)
    angv = 0.15 * w * np.stack([np.cos(col(ph) + 0.3 * seg_k), np.cos(2 * col(ph) + 0.7 * seg_k),
                                -0.3 * np.sin(col(ph) + 0.2 * seg_k)], axis=-1) + rng.normal(0, 0.01, pos.shape)
    anga = rng.normal(0, 1.5, pos.shape)
    # foot contacts: each foot on the ground 60 % of its cycle, heel first then toe
    cyc_r = (STRIDE_HZ * t) % 1.0
    cyc_l = (STRIDE_HZ * t + 0.5) % 1.0
    contacts = np.stack([cyc_l < 0.45, (cyc_l > 0.1) & (cyc_l < 0.6),
                         cyc_r < 0.45, (cyc_r > 0.1) & (cyc_r < 0.6)], axis=1).astype(float)
    # sensors
    sfa = rng.normal(0, 0.8, (n, 3 * N_SEN))
    smf = 0.5 * np.tile([0.3, -0.4, -0.8], N_SEN)[None, :] + rng.normal(0, 0.02, (n, 3 * N_SEN))
    srv = 1.2 + 0.1 * np.sin(col(ph)[..., None] + np.arange(3 * N_SEN).reshape(1, N_SEN, 3))
    sori = _quat(srv, np).reshape(n, -1)
    # joint angles (abd/add, int/ext rotation, flexion/extension) in degrees
    ja = 2.0 * np.sin(col(ph)[..., None] + np.arange(3 * N_JNT).reshape(1, N_JNT, 3))
    ja += rng.normal(0, 0.3, ja.shape)
    jnames = [j[0] for j in JOINTS]
    for side_name, off in (("Right", 0.0), ("Left", np.pi)):
        p = ph + off
        ja[:, jnames.index(f"j{side_name}Hip"), 2] = 15 + 25 * np.sin(p)
        ja[:, jnames.index(f"j{side_name}Hip"), 0] = 4 * np.sin(p + 0.5)
        ja[:, jnames.index(f"j{side_name}Knee"), 2] = 35 - 30 * np.cos(p - 1.2) + 5 * np.sin(2 * p)
        ja[:, jnames.index(f"j{side_name}Ankle"), 2] = 8 * np.sin(p + 1.0)
    ja = ja.reshape(n, -1)
    jaxzy = ja + rng.normal(0, 0.5, ja.shape)
    ergo = 10 * np.sin(col(ph) + np.arange(3 * len(ERGO))[None, :]) + 20
    com = np.stack([1.2 * t, 0.01 * np.sin(ph / 2), 0.95 + 0.02 * np.sin(2 * ph)], axis=1)
    values = np.concatenate(
        [ori, pos.reshape(n, -1), vel.reshape(n, -1), acc.reshape(n, -1), angv.reshape(n, -1),
         anga.reshape(n, -1), contacts, sfa, smf, sori, ja, jaxzy, ergo, com], axis=1)
    assert values.shape[1] == FRAME_WIDTH
    ms_rel = np.floor(t * 1000 + 0.5).astype(np.int64)
    return idx, ms_rel, values


def generate(path: Path, size_mb: float, seed: int = 0) -> int:
    """Write a synthetic MVN 2019 full-body MVNX of about ``size_mb`` MB; return n frames."""
    import numpy as np

    rng = np.random.default_rng(seed)
    template = _frame_template()
    t0_ms = 1546336800000  # 2019-01-01 10:00:00 UTC, as ms attribute
    probe_idx, probe_ms, probe = _frame_values(0, 64, np.random.default_rng(seed), np)
    per_frame = sum(len(template % (0, 0, "10:00:00:00", 0, *row)) for row in probe.tolist()) / 64
    header = _header(0, np)
    target = size_mb * 1e6
    n_frames = max(1, int((target - len(header) - len(_FOOTER)) / per_frame))
    chunk = 2000
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(header)
        for i0 in range(0, n_frames, chunk):
            n = min(chunk, n_frames - i0)
            idx, ms_rel, values = _frame_values(i0, n, rng, np)
            buf = []
            for i, ms, row in zip(idx.tolist(), ms_rel.tolist(), values.tolist()):
                sec, fr = divmod(i, RATE_HZ)
                tc = "%02d:%02d:%02d:%02d" % (10 + sec // 3600, sec // 60 % 60, sec % 60, fr)
                buf.append(template % (ms, i, tc, t0_ms + ms, *row))
            fh.write("".join(buf))
        fh.write(_FOOTER)
    return n_frames


def generate_workbook(path: Path, n_frames: int, seed: int = 0) -> None:
    """The trial of :func:`generate` (same seed, same frames) as an MVN Analyze Excel export.

    Every block of the MVNX frames becomes its sheet (foot contacts have none),
    MVN-named where gaitcli reads it; values rounded to 6 decimals as in the MVNX.
    """
    import numpy as np

    from gaitcli.io import mvn_excel_writer as writer
    from gaitcli.io import mvn_sheets as names

    rng = np.random.default_rng(seed)
    parts = [_frame_values(i0, min(2000, n_frames - i0), rng, np) for i0 in range(0, n_frames, 2000)]
    values = np.round(np.concatenate([v for _, _, v in parts]), 6)
    frames = np.concatenate([i for i, _, _ in parts])
    seg_cols = {ax: [c for s in SEGMENTS for c in names.segment_columns(s, ax)]
                for ax in (names.POSITION_AXES, names.QUATERNION_AXES)}
    sen_cols = {ax: [f"{names.SEGMENT_NAMES[s]} {a}" for s in SENSORS for a in ax]
                for ax in (names.POSITION_AXES, names.QUATERNION_AXES)}
    joint_cols = [c for j, _, _ in JOINTS for c in names.joint_columns(j)]
    xyz, quat = names.POSITION_AXES, names.QUATERNION_AXES
    columns = {
        "orientation": (names.ORIENTATION, seg_cols[quat]), "position": (names.POSITION, seg_cols[xyz]),
        "velocity": ("Segment Velocity", seg_cols[xyz]), "acceleration": ("Segment Acceleration", seg_cols[xyz]),
        "angularVelocity": ("Segment Angular Velocity", seg_cols[xyz]),
        "angularAcceleration": ("Segment Angular Acceleration", seg_cols[xyz]),
        "sensorFreeAcceleration": ("Sensor Free Acceleration", sen_cols[xyz]),
        "sensorMagneticField": ("Sensor Magnetic Field", sen_cols[xyz]),
        "sensorOrientation": ("Sensor Orientation - Quat", sen_cols[quat]),
        "jointAngle": (names.ANGLES, joint_cols), "jointAngleXZY": ("Joint Angles XZY", joint_cols),
        "jointAngleErgo": ("Ergonomic Joint Angles ZXY", [f"{e} {a}" for e, _, _ in ERGO for a in
                                                          ("Lateral Bending", "Axial Bending", "Flexion/Extension")]),
        "centerOfMass": ("Center of Mass", ["CoM pos x", "CoM pos y", "CoM pos z"]),
    }
    sheets, start = {}, 0
    for block, width in BLOCKS:
        if block in columns:
            name, cols = columns[block]
            assert len(cols) == width, block
            sheets[name] = (cols, values[:, start:start + width])
        start += width
    order = [names.ORIENTATION, names.POSITION] + [n for n in sheets if n not in (names.ORIENTATION, names.POSITION)]
    writer.write_workbook(path, frames, {n: sheets[n] for n in order}, writer.info_rows(float(RATE_HZ)))


# --------------------------------------------------------------------------
# Child processes: one method each, prints one JSON line
# --------------------------------------------------------------------------

def _peak_rss_mb(resource) -> float:
    """Peak RSS of this process (MB).

    ``VmHWM`` of /proc/self/status is the high-water mark of this process's own
    address space.  ``ru_maxrss`` is not used on Linux: it survives ``exec`` and
    so includes the RSS the parent had when it forked the child.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _child(method: str, path: str, dump: str | None) -> None:
    import resource
    import xml.etree.ElementTree as ET  # noqa: F401  (same import set in every child)

    import numpy as np
    from lxml import etree

    from gaitcli.io import read_recording

    result: dict = {"method": method}
    ja = None
    t0 = time.perf_counter()
    if method == "baseline":
        pass
    elif method in ("gaitcli", "excel"):
        rec = read_recording(path)
        ja = rec.joint_angles.reshape(rec.n_frames, -1)  # the hip and knee joints (LEG_COLUMNS of the others)
        result["n_frames"] = rec.n_frames
        kept = rec.frame_index.nbytes + rec.time_s.nbytes + rec.joint_angles.nbytes
        kept += sum(a.nbytes for a in rec.positions.values())
        kept += sum(a.nbytes for a in rec.orientations.values())
        kept += sum(a.nbytes for a in (rec.contacts or {}).values())
        result["kept_bytes"] = int(kept)
    elif method == "mvnx_pkg":
        import mvnx

        m = mvnx.load(path)
        ja = np.asarray(m.jointAngle, dtype=float)[:, LEG_COLUMNS]
        result["n_frames"] = int(ja.shape[0])
    elif method == "etree_full":
        tree = ET.parse(path)
        root = tree.getroot()
        texts = [f.find("{%s}jointAngle" % NS).text for f in root.iter(FRAME_TAG)
                 if f.get("type", "normal") == "normal"]
        ja = np.array(" ".join(texts).split(), dtype=float).reshape(len(texts), -1)[:, LEG_COLUMNS]
        result["n_frames"] = len(texts)
    elif method == "ingest_cli":
        from gaitcli.cli import app

        out_dir = Path(tempfile.mkdtemp(prefix="gaitcli-ingest-out-"))
        try:
            code = app(["ingest", path, "-o", str(out_dir / "frames.csv"), "--jobs", "1"], standalone_mode=False)
            result["exit"] = code
            result["out_bytes"] = (out_dir / "frames.csv").stat().st_size
        finally:
            shutil.rmtree(out_dir, ignore_errors=True)
    elif method in ("csv_pandas", "csv_fast"):
        from gaitcli.dataset import InputFile
        from gaitcli.ingest import frames_csv, frames_table
        from gaitcli.pipeline import Pipeline

        item = InputFile(Path(path), "S1")
        legs = Pipeline().legs(item, "both")
        t0 = time.perf_counter()
        text = (frames_table(item, legs).to_csv(index=False, header=False, lineterminator="\n")
                if method == "csv_pandas" else frames_csv(item, legs))
        result["out_bytes"] = len(text)
        if dump:
            Path(dump).write_text(text)
            dump = None
    elif method == "lxml_scan":
        n = 0
        for _, elem in etree.iterparse(path, events=("end",), tag=FRAME_TAG):
            n += 1
            elem.clear(keep_tail=False)
            while elem.getprevious() is not None:
                del elem.getparent()[0]
        result["n_frames"] = n
    else:
        raise SystemExit(f"unknown method {method}")
    result["wall_s"] = time.perf_counter() - t0
    result["maxrss_mb"] = _peak_rss_mb(resource)
    if dump and ja is not None:
        np.save(dump, ja)
    print("RESULT " + json.dumps(result), flush=True)


def run_child(method: str, path: Path, dump: Path | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", method, str(path)]
    if dump is not None:
        cmd += ["--dump", str(dump)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    outer = time.perf_counter() - t0
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            res = json.loads(line[7:])
            res["process_s"] = outer
            res["ok"] = True
            return res
    err = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    return {"method": method, "ok": False, "error": f"exit {proc.returncode}: {err}"}


def measure(method: str, path: Path, repeats: int, dump: Path | None = None) -> dict:
    runs = [run_child(method, path, dump if i == 0 else None) for i in range(repeats)]
    good = [r for r in runs if r["ok"]]
    if not good:
        return runs[0]
    best = min(good, key=lambda r: r["wall_s"])
    best = dict(best)
    best["runs"] = len(good)
    best["walls"] = [round(r["wall_s"], 3) for r in good]
    best["maxrss_mb"] = max(r["maxrss_mb"] for r in good)  # conservative: worst run
    return best


# --------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------

LABELS = {
    "gaitcli": "(a) gaitcli read_recording",
    "mvnx_pkg": "(b) PyPI mvnx.load (whole file)",
    "etree_full": "(c) xml.etree parse + jointAngle",
    "lxml_scan": "(d) bare lxml iterparse scan",
    "baseline": "baseline (imports only)",
    "excel_mvnx": "(h) the Excel trial's MVNX, read_recording",
    "excel": "(h) the same trial, .xlsx, read_recording",
    "ingest_cli": "(e) gait ingest -o out.csv (end to end)",
    "csv_pandas": "(f) CSV rows by pandas to_csv",
    "csv_fast": "(g) CSV rows by frames_csv",
}


def _lxml_version() -> str:
    try:
        from lxml import etree

        return ".".join(map(str, etree.LXML_VERSION[:3]))
    except ImportError:
        return "missing"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size-mb", type=float, default=100.0, help="size of the big file (MB)")
    ap.add_argument("--small-mb", type=float, default=25.0, help="size of the memory-growth file")
    ap.add_argument("--keep", type=Path, help="keep the generated big file at this path")
    ap.add_argument("--repeats", type=int, default=3, help="runs of the fast methods (best wall)")
    ap.add_argument("--no-mvnx-pkg", action="store_true", help="skip the PyPI mvnx package")
    ap.add_argument("--xlsx-mb", type=float, default=100.0, help="size of the MVN Excel workbook (MB)")
    ap.add_argument("--no-excel", action="store_true", help="skip the MVN Excel workbook of the same trial")
    ap.add_argument("--child", nargs=1, help=argparse.SUPPRESS)
    ap.add_argument("--dump", help=argparse.SUPPRESS)
    ap.add_argument("path", nargs="?", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _child(args.child[0], args.path, args.dump)
        return 0

    import numpy as np

    tmp = Path(tempfile.mkdtemp(prefix="gaitcli-ingest-"))
    try:
        big = args.keep if args.keep else tmp / "fullbody_big.mvnx"
        small = tmp / "fullbody_small.mvnx"
        t0 = time.perf_counter()
        n_big = generate(big, args.size_mb, seed=0)
        gen_s = time.perf_counter() - t0
        n_small = generate(small, args.small_mb, seed=1)
        size_big = big.stat().st_size / 1e6
        size_small = small.stat().st_size / 1e6
        book, trial = tmp / "trial.xlsx", tmp / "trial.mvnx"
        if not args.no_excel:  # a workbook of about --xlsx-mb and the MVNX of the same trial (frames, values)
            t1 = time.perf_counter()
            generate_workbook(book, 1000, seed=2)
            per_frame = book.stat().st_size / 1000
            n_trial = generate(trial, args.xlsx_mb * 1e6 / per_frame * size_big * 1e6 / n_big / 1e6, seed=2)
            generate_workbook(book, n_trial, seed=2)
            print(f"generated {book.name}: {book.stat().st_size / 1e6:.1f} MB, {len(BLOCKS) - 1} data sheets, "
                  f"and {trial.name}: {trial.stat().st_size / 1e6:.1f} MB, the same {n_trial} frames, in "
                  f"{time.perf_counter() - t1:.1f} s")
        load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
        print(f"machine: {platform.platform()}, {os.cpu_count()} cores, python {platform.python_version()}, "
              f"numpy {np.__version__}, lxml {_lxml_version()}, {_dt.date.today().isoformat()}, "
              f"load average {load[0]:.2f}")
        print(f"generated {big.name}: {size_big:.1f} MB, {n_big} normal frames "
              f"({n_big / RATE_HZ / 60:.1f} min at {RATE_HZ} Hz), {FRAME_WIDTH} values/frame, "
              f"in {gen_s:.1f} s; {small.name}: {size_small:.1f} MB, {n_small} frames")

        have_pkg = False
        if not args.no_mvnx_pkg:
            probe = subprocess.run([sys.executable, "-c", "import mvnx; print(mvnx.__version__)"],
                                   capture_output=True, text=True)
            have_pkg = probe.returncode == 0
            if not have_pkg:
                print("PyPI mvnx not importable (pip install mvnx): skipped")
            else:
                print(f"PyPI mvnx {probe.stdout.strip()} found")

        res = {}
        res["baseline"] = measure("baseline", big, args.repeats)
        res["lxml_scan"] = measure("lxml_scan", big, args.repeats)
        res["gaitcli"] = measure("gaitcli", big, args.repeats, dump=tmp / "ja_gaitcli.npy")
        res["etree_full"] = measure("etree_full", big, args.repeats, dump=tmp / "ja_etree.npy")
        if have_pkg:
            res["mvnx_pkg"] = measure("mvnx_pkg", big, 1, dump=tmp / "ja_mvnx.npy")
        res_small = measure("gaitcli", small, args.repeats)
        res["ingest_cli"] = measure("ingest_cli", big, args.repeats)
        cli_small = measure("ingest_cli", small, args.repeats)
        res["csv_pandas"] = measure("csv_pandas", big, 1, dump=tmp / "rows_pandas.csv")
        res["csv_fast"] = measure("csv_fast", big, args.repeats, dump=tmp / "rows_fast.csv")
        if not args.no_excel:
            res["excel_mvnx"] = measure("gaitcli", trial, args.repeats, dump=tmp / "ja_trial.npy")
            res["excel"] = measure("excel", book, args.repeats, dump=tmp / "ja_excel.npy")

        base = res["baseline"]["maxrss_mb"]
        print()
        print(f"{'method':40s} {'wall s':>7s} {'process s':>9s} {'runs':>4s} {'peak RSS MB':>12s} {'net MB':>7s} "
              f"{'frames':>7s}")
        for key in ("gaitcli", "mvnx_pkg", "etree_full", "lxml_scan", "baseline", "ingest_cli", "csv_pandas",
                    "csv_fast", "excel_mvnx", "excel"):
            r = res.get(key)
            if r is None:
                continue
            if not r["ok"]:
                print(f"{LABELS[key]:40s} FAILED: {r['error']}")
                continue
            print(f"{LABELS[key]:40s} {r['wall_s']:7.2f} {r['process_s']:9.2f} {r['runs']:4d} {r['maxrss_mb']:12.1f} "
                  f"{r['maxrss_mb'] - base:7.1f} {r.get('n_frames', ''):>7}")

        # correctness
        print()
        ja_a = np.load(tmp / "ja_gaitcli.npy") if (tmp / "ja_gaitcli.npy").exists() else None
        for key, fname in (("etree_full", "ja_etree.npy"), ("mvnx_pkg", "ja_mvnx.npy")):
            f = tmp / fname
            if ja_a is None or not f.exists():
                continue
            other = np.load(f)
            if other.shape != ja_a.shape:
                print(f"jointAngle agreement gaitcli vs {key}: SHAPE MISMATCH {ja_a.shape} vs {other.shape}")
            else:
                print(f"hip and knee jointAngle agreement gaitcli vs {key}: shape {ja_a.shape}, "
                      f"max |diff| = {np.max(np.abs(ja_a - other)):.3g}")

        if (tmp / "ja_trial.npy").exists() and (tmp / "ja_excel.npy").exists():
            a, b = np.load(tmp / "ja_trial.npy"), np.load(tmp / "ja_excel.npy")
            same = a.shape == b.shape
            print(f"hip and knee angles, .xlsx vs MVNX of the same trial: shape {b.shape}, max |diff| = "
                  f"{np.max(np.abs(a - b)) if same else 'SHAPE MISMATCH'}")

        # targets
        ga = res["gaitcli"]
        peers = [res[k] for k in ("mvnx_pkg", "etree_full") if k in res and res[k]["ok"]]
        print()
        verdicts = []
        if ga["ok"] and peers:
            fastest = min(peers, key=lambda r: r["wall_s"])
            leanest = min(peers, key=lambda r: r["maxrss_mb"])
            speed = fastest["wall_s"] / ga["wall_s"]
            verdicts.append(("speed: fastest whole-file peer wall / gaitcli wall", speed, ">= 10",
                             speed >= 10, LABELS[fastest["method"]]))
            mem_gross = ga["maxrss_mb"] / leanest["maxrss_mb"]
            mem_net = (ga["maxrss_mb"] - base) / max(leanest["maxrss_mb"] - base, 1e-9)
            verdicts.append(("memory: gaitcli peak RSS / leanest peer peak RSS (net of baseline)",
                             mem_net, "<= 0.20", mem_net <= 0.2, LABELS[leanest["method"]]))
            verdicts.append(("memory: same, gross (interpreter included)", mem_gross, "<= 0.20",
                             mem_gross <= 0.2, LABELS[leanest["method"]]))
        if ga["ok"] and res["lxml_scan"]["ok"]:
            over = ga["wall_s"] / res["lxml_scan"]["wall_s"]
            verdicts.append(("overhead: gaitcli wall / bare lxml scan wall", over, "<= 1.5",
                             over <= 1.5, LABELS["lxml_scan"]))
        cli, scan = res["ingest_cli"], res["lxml_scan"]
        if cli["ok"] and scan["ok"]:
            over = cli["wall_s"] / scan["wall_s"]
            verdicts.append(("end to end: gait ingest -o out.csv wall / bare lxml scan wall (in the child)", over,
                             "<= 3", over <= 3, LABELS["lxml_scan"]))
            over_p = cli["process_s"] / scan["process_s"]
            verdicts.append(("end to end, whole processes (interpreter start and imports included)", over_p,
                             "<= 3", over_p <= 3, LABELS["lxml_scan"]))
            verdicts.append(("end to end: gait ingest peak RSS MB", cli["maxrss_mb"], "<= 150",
                             cli["maxrss_mb"] <= 150, "-"))
        if res["csv_pandas"]["ok"] and res["csv_fast"]["ok"]:
            same = (tmp / "rows_pandas.csv").read_bytes() == (tmp / "rows_fast.csv").read_bytes()
            gain = res["csv_pandas"]["wall_s"] / res["csv_fast"]["wall_s"]
            verdicts.append((f"CSV rows: pandas to_csv wall / frames_csv wall (byte-identical: {same})", gain,
                             ">= 2", gain >= 2 and same, LABELS["csv_pandas"]))
        xl, xm = res.get("excel"), res.get("excel_mvnx")
        if xl is not None and xl["ok"] and xm["ok"]:
            ratio = xl["wall_s"] / xm["wall_s"]
            verdicts.append(("MVN Excel: .xlsx read wall / MVNX read wall (the same trial)", ratio, "<= 3",
                             ratio <= 3, LABELS["excel_mvnx"]))
            verdicts.append(("MVN Excel: .xlsx read peak RSS MB", xl["maxrss_mb"], "<= 300", xl["maxrss_mb"] <= 300,
                             "-"))
        for name, value, target, ok, peer in verdicts:
            print(f"{'PASS' if ok else 'FAIL'}  {name}: {value:.2f} (target {target}; peer {peer})")
        if ga["ok"] and res.get("mvnx_pkg", {}).get("ok"):
            pk = res["mvnx_pkg"]
            print(f"info  PyPI mvnx / gaitcli: wall {pk['wall_s'] / ga['wall_s']:.1f}x, gaitcli peak RSS / "
                  f"PyPI mvnx peak RSS {ga['maxrss_mb'] / pk['maxrss_mb']:.2f} gross, "
                  f"{(ga['maxrss_mb'] - base) / (pk['maxrss_mb'] - base):.2f} net")

        # memory growth
        if ga["ok"] and res_small["ok"]:
            d_rss = ga["maxrss_mb"] - res_small["maxrss_mb"]
            d_frames = ga["n_frames"] - res_small["n_frames"]
            kept_pf = ga["kept_bytes"] / ga["n_frames"]
            print()
            print(f"memory growth (gaitcli): {res_small['n_frames']} -> {ga['n_frames']} frames "
                  f"({size_small:.0f} -> {size_big:.0f} MB): peak RSS {res_small['maxrss_mb']:.1f} -> "
                  f"{ga['maxrss_mb']:.1f} MB, +{d_rss:.1f} MB = {d_rss * 2**20 / d_frames:.0f} B/frame")
            print(f"  arrays kept in the Recording: {kept_pf:.0f} B/frame x {d_frames} frames = "
                  f"{kept_pf * d_frames / 2**20:.1f} MB")
            print(f"  RSS growth / kept arrays = {d_rss / (kept_pf * d_frames / 2**20):.2f}; "
                  f"per MB of file: {d_rss / (size_big - size_small):.3f} MB")
            cli = res["ingest_cli"]
            if cli["ok"] and cli_small["ok"]:
                d_cli = cli["maxrss_mb"] - cli_small["maxrss_mb"]
                per_frame = d_cli * 2**20 / d_frames
                print(f"memory growth (gait ingest): peak RSS {cli_small['maxrss_mb']:.1f} -> "
                      f"{cli['maxrss_mb']:.1f} MB, "
                      f"+{d_cli:.1f} MB = {per_frame:.0f} B/frame; fixed part "
                      f"{cli['maxrss_mb'] - per_frame * ga['n_frames'] / 2**20:.1f} MB")
        load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
        print(f"\nload average at the end: {load[0]:.2f} (other processes share the machine)")
        return 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
