"""Sheet and column names of MVN Analyze's "Export > Excel" (and of the per-sheet CSV files labs save from it).

MVN Analyze writes one workbook per trial, one sheet per quantity.  The
names below are those of MVN Analyze 2020-2022 exports as public analysis
scripts read them (sheet lists of biomechZoo's ``xsens2zoo``, the ActionNet
Xsens streamer's Excel import, and several lab scripts reading "Joint Angles
ZXY", "Segment Position", "Segment Orientation - Quat" and "General
Information"):

* every data sheet has a header row, its first column ``Frame`` (the frame
  number) and then one column per segment or joint and axis, in the body
  model's order: ``Pelvis x`` ... ``Left Toe z`` (``Segment Position``,
  metres, Z up), ``Pelvis q0`` ... ``Left Toe q3`` (``Segment Orientation -
  Quat``, scalar first as MVNX), ``Right Hip Abduction/Adduction``,
  ``Right Hip Internal/External Rotation``, ``Right Hip Flexion/Extension``
  (``Joint Angles ZXY``, degrees, the MVNX ``jointAngle`` triple);
* ``General Information`` is a two-column list of labels and values
  (``MVN version``, ..., ``Frame Rate``, ...), without a header row.

The 23 segments and 22 joints are those of MVNX
(:data:`gaitcli.io.mvnx_writer.SEGMENTS`, :data:`~gaitcli.io.mvnx_writer.JOINTS`),
named with spaces (``RightUpperLeg`` is ``Right Upper Leg``, ``jRightHip`` is
``Right Hip``).
"""

from __future__ import annotations

from gaitcli.io.mvnx_writer import JOINTS, SEGMENTS

INFO = "General Information"
ANGLES = "Joint Angles ZXY"
POSITION = "Segment Position"
ORIENTATION = "Segment Orientation - Quat"

#: The sheets of a full MVN Analyze Excel export, in workbook order (gaitcli reads the four above).
EXPORT_SHEETS: tuple[str, ...] = (
    INFO, "Markers", ORIENTATION, "Segment Orientation - Euler", POSITION, "Segment Velocity",
    "Segment Acceleration", "Segment Angular Velocity", "Segment Angular Acceleration", ANGLES,
    "Joint Angles XZY", "Ergonomic Joint Angles ZXY", "Ergonomic Joint Angles XZY", "Center of Mass",
    "Sensor Free Acceleration", "Sensor Magnetic Field", "Sensor Orientation - Quat", "Sensor Orientation - Euler",
)  # fmt: skip

#: First column of every data sheet.
FRAME = "Frame"
#: The ``General Information`` label whose value is the sampling rate in Hz.
FRAME_RATE = "Frame Rate"
#: The ``General Information`` label of the exporting software's version.
MVN_VERSION = "MVN version"

POSITION_AXES = ("x", "y", "z")
QUATERNION_AXES = ("q0", "q1", "q2", "q3")

#: MVNX segment label -> Excel segment name.
SEGMENT_NAMES: dict[str, str] = dict(zip(SEGMENTS, (
    "Pelvis", "L5", "L3", "T12", "T8", "Neck", "Head",
    "Right Shoulder", "Right Upper Arm", "Right Forearm", "Right Hand",
    "Left Shoulder", "Left Upper Arm", "Left Forearm", "Left Hand",
    "Right Upper Leg", "Right Lower Leg", "Right Foot", "Right Toe",
    "Left Upper Leg", "Left Lower Leg", "Left Foot", "Left Toe",
), strict=True))  # fmt: skip

#: MVNX joint label -> Excel joint name.
JOINT_NAMES: dict[str, str] = dict(zip(JOINTS, (
    "L5S1", "L4L3", "L1T12", "T9T8", "T1C7", "C1 Head",
    "Right T4 Shoulder", "Right Shoulder", "Right Elbow", "Right Wrist",
    "Left T4 Shoulder", "Left Shoulder", "Left Elbow", "Left Wrist",
    "Right Hip", "Right Knee", "Right Ankle", "Right Ball Foot",
    "Left Hip", "Left Knee", "Left Ankle", "Left Ball Foot",
), strict=True))  # fmt: skip

_LIMB = ("Abduction/Adduction", "Internal/External Rotation", "Flexion/Extension")
_ARM = ("Ulnar Deviation/Radial Deviation", "Pronation/Supination", "Flexion/Extension")
_ANKLE = ("Abduction/Adduction", "Internal/External Rotation", "Dorsiflexion/Plantarflexion")


def joint_axes(joint: str) -> tuple[str, str, str]:
    """The three ``Joint Angles ZXY`` axis names of an MVNX joint, in ``jointAngle`` order."""
    name = JOINT_NAMES[joint]
    if joint == "jL5S1":
        return ("Lateral Bending", "Axial Bending", "Flexion/Extension")
    if joint in ("jL4L3", "jL1T12", "jT9T8", "jT1C7", "jC1Head"):
        return ("Lateral Bending", "Axial Rotation", "Flexion/Extension")
    if name.endswith(("Elbow", "Wrist")):
        return _ARM
    if name.endswith("Ankle"):
        return _ANKLE
    return _LIMB


def joint_columns(joint: str) -> tuple[str, str, str]:
    """``("Right Hip Abduction/Adduction", "Right Hip Internal/External Rotation", "Right Hip Flexion/Extension")``."""
    name = JOINT_NAMES[joint]
    return tuple(f"{name} {axis}" for axis in joint_axes(joint))  # type: ignore[return-value]


def segment_columns(segment: str, axes: tuple[str, ...]) -> tuple[str, ...]:
    """``("Pelvis x", "Pelvis y", "Pelvis z")`` for ``segment="Pelvis"`` and the position axes."""
    return tuple(f"{SEGMENT_NAMES[segment]} {axis}" for axis in axes)
