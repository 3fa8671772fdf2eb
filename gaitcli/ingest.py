"""Recordings to the tidy per-frame table of ``gait ingest``.

:class:`IngestTask` runs on worker processes or a Dask cluster
(:mod:`gaitcli.parallel`): it is given a path (an
:class:`~gaitcli.dataset.InputFile`), not arrays, and does the parsing where
it runs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable

import numpy as np

from gaitcli.dataset import InputFile
from gaitcli.errors import GaitDataError
from gaitcli.kinematics import LegKinematics

if TYPE_CHECKING:  # pandas and scipy are imported only once needed (keeps failing reads light)
    import pandas as pd

    from gaitcli.pipeline import Pipeline

#: The MVNX channels the table is made of (segment positions and orientations are not read).
FRAME_CHANNELS = ("jointAngle", "footContacts")
#: Columns of the ``gait ingest`` table, in order.
FRAME_COLUMNS = (
    "file", "subject", "side", "frame", "time_s", "hip_flex_deg", "knee_flex_deg",
    "q1", "q2", "u1", "u2", "heel_contact", "toe_contact",
)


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


def _contact_cells(values: np.ndarray | None, n: int) -> list[str]:
    if values is None:
        return [""] * n
    return np.where(np.asarray(values, dtype=bool), "1", "0").tolist()


#: Rows encoded at a time by :func:`frames_csv` (its temporary cell strings stay within a few MB).
CSV_BLOCK_ROWS = 4096


def frames_csv(item: InputFile, legs: list[LegKinematics]) -> str:
    """The rows of :func:`frames_table` as CSV without the header, byte for byte as ``to_csv`` writes them.

    ``"".join(frames_csv_blocks(item, legs))``.
    """
    return "".join(frames_csv_blocks(item, legs))


def frames_csv_blocks(item: InputFile, legs: list[LegKinematics]) -> list[str]:
    """The CSV rows of :func:`frames_csv` in blocks of :data:`CSV_BLOCK_ROWS` rows (never joined: less memory).

    Built column by column with numpy's shortest round-trip float formatting
    (what pandas uses) instead of pandas' per-row writer: about 4-5x faster.
    Text cells are spreadsheet-safe (:func:`gaitcli.io.tables.spreadsheet_safe_text`).
    """
    from gaitcli.io.tables import csv_block, csv_fields, number_cells

    blocks = []
    for leg in legs:
        prefix = csv_fields([str(item.path), item.subject, leg.side])
        for start in range(0, leg.n_frames, CSV_BLOCK_ROWS):  # bounded temporary cell lists
            rows = slice(start, start + CSV_BLOCK_ROWS)
            n = len(leg.frame_index[rows])
            contacts = [None if c is None else c[rows] for c in (leg.heel_contact, leg.toe_contact)]
            columns = [number_cells(leg.frame_index[rows]), number_cells(leg.time_s[rows]),
                       number_cells(leg.hip_flex_deg[rows]), number_cells(leg.knee_flex_deg[rows]),
                       number_cells(leg.x[rows, 0]), number_cells(leg.x[rows, 1]),
                       number_cells(leg.u[rows, 0]), number_cells(leg.u[rows, 1]),
                       *(_contact_cells(c, n) for c in contacts)]
            blocks.append(csv_block(prefix, columns))
    return blocks


@dataclass(frozen=True)
class IngestTask:
    """Worker task of ``gait ingest``: one file's frames table, or the error that made it unreadable.

    With ``as_csv`` the table comes back as its CSV rows without the header,
    in blocks, encoded where the task ran (:func:`frames_csv_blocks`, for
    :func:`write_csv_rows`).  Only :data:`FRAME_CHANNELS` are read of an MVNX
    file: a broken ``position`` block does not stop ``gait ingest`` (it stops
    ``gait cycles``, which uses it).
    """

    item: InputFile
    side: str
    pipeline: "Pipeline"
    as_csv: bool

    def __call__(self) -> "pd.DataFrame | list[str] | GaitDataError":
        try:
            legs = self.pipeline.legs(self.item, self.side, channels=FRAME_CHANNELS)
            return frames_csv_blocks(self.item, legs) if self.as_csv else frames_table(self.item, legs)
        except GaitDataError as exc:
            return exc


def write_csv_rows(chunks: Iterable[list[str]], columns, out: str | None) -> None:
    """Write the header and the CSV rows of :class:`IngestTask` to ``out`` (atomically) or stdout.

    ``chunks`` holds each file's blocks of rows (:func:`frames_csv_blocks`);
    they are written as they come (an iterator lets writing overlap the
    remaining tasks).  The bytes equal :func:`gaitcli.io.tables.write_table` of
    the concatenated tables.
    """
    from gaitcli.io.tables import write_text

    write_text(itertools.chain([",".join(columns) + "\n"], itertools.chain.from_iterable(chunks)), out)
