"""Recordings to the tidy per-frame table of ``gait ingest``."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gaitcli.dataset import InputFile
from gaitcli.io import read_recording
from gaitcli.kinematics import DerivativeFilter, LegKinematics, leg_kinematics

if TYPE_CHECKING:  # pandas is imported only once a table is built (keeps failing reads light)
    import pandas as pd

#: Columns of the ``gait ingest`` table, in order.
FRAME_COLUMNS = (
    "file", "subject", "side", "frame", "time_s", "hip_flex_deg", "knee_flex_deg",
    "q1", "q2", "u1", "u2", "heel_contact", "toe_contact",
)


def sides_of(side: str) -> tuple[str, ...]:
    """``"both"`` -> ("left", "right"); otherwise the side itself."""
    return ("left", "right") if side == "both" else (side,)


def load_legs(
    item: InputFile, side: str = "both", *, derivative: DerivativeFilter = DerivativeFilter()
) -> list[LegKinematics]:
    """Read one file and return the two-link kinematics of the requested side(s)."""
    rec = read_recording(item.path)
    return [leg_kinematics(rec, s, derivative=derivative) for s in sides_of(side)]


def _contact_column(values: np.ndarray | None, n: int) -> "pd.Series":
    import pandas as pd

    if values is None:
        return pd.Series(pd.array([pd.NA] * n, dtype="Int8"))
    return pd.Series(pd.array(values.astype(np.int8), dtype="Int8"))


def frames_table(item: InputFile, legs: list[LegKinematics]) -> "pd.DataFrame":
    """One row per frame and side (columns :data:`FRAME_COLUMNS`).

    ``q1, q2`` in radians and ``u1, u2`` in rad/s (see :mod:`gaitcli.kinematics`);
    contacts are 1/0, blank when the file has none.
    """
    import pandas as pd

    parts = []
    for leg in legs:
        n = leg.n_frames
        parts.append(
            pd.DataFrame(
                {
                    "file": str(item.path),
                    "subject": item.subject,
                    "side": leg.side,
                    "frame": leg.frame_index,
                    "time_s": leg.time_s,
                    "hip_flex_deg": leg.hip_flex_deg,
                    "knee_flex_deg": leg.knee_flex_deg,
                    "q1": leg.x[:, 0],
                    "q2": leg.x[:, 1],
                    "u1": leg.u[:, 0],
                    "u2": leg.u[:, 1],
                    "heel_contact": _contact_column(leg.heel_contact, n),
                    "toe_contact": _contact_column(leg.toe_contact, n),
                }
            )
        )
    return concat_tables(parts, FRAME_COLUMNS)


def concat_tables(tables: list, columns) -> "pd.DataFrame":
    """Tables stacked in order, or an empty table with ``columns``."""
    import pandas as pd

    return pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=list(columns))
