"""Bias of a kinematic detector against reference events, and its correction.

Kinematic detectors have a systematic offset against force plates (Zeni et
al. 2008 heel strikes are typically 20-30 ms early on a treadmill), which
differs between detectors and can differ between sides.  It is estimated from
trials that carry reference events (C3D ``EVENT`` section or force plates) and
stored as a time offset per detector, side and event kind; :class:`OffsetEvents`
applies it.  :func:`calibrate` makes the stored form, an
:class:`EventCalibration` (``gait calibrate-events``): one detector with its
parameters, the offsets and measured bias per side, and the trials it came
from; :class:`CalibratedEvents` is that detector corrected, which a
:class:`gaitcli.pipeline.Pipeline` holds and a model file stores.

Matching rule: each reference event is paired with the nearest detected event
of the same side and kind within ``max_lag_s``; unmatched reference events
(missed detections) are counted but give no error.  Error = detected minus
reference time, in seconds (negative = early).  The offset is minus the mean
error, so that the corrected events have zero mean error on the calibration
trials.  Offsets are kept in seconds and rounded to whole frames where they
are applied, so a calibration made at 100 Hz applies at 60 Hz.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass, replace
from typing import Any, Iterable, Mapping

import numpy as np

from gaitcli.dataset import check_input_file, sha256_file
from gaitcli.errors import GaitDataError, GaitUsageError
from gaitcli.events._base import GaitEvents, shift
from gaitcli.events._recorded import ForcePlateEvents
from gaitcli.kinematics import LegKinematics

#: Event kinds, as attribute names of :class:`GaitEvents`.
KINDS = ("heel_strike", "toe_off")
#: Reference sources, best first (``Recording.events`` keys).
REFERENCE_SOURCES = ("file", "forceplate")
#: Both sides: a calibration covers both, so no side is left silently uncorrected.
SIDES = ("left", "right")
#: Largest |offset| a calibration may hold, seconds: a detector further off than this has failed, it is not biased.
MAX_OFFSET_S = 0.2
#: ``format`` and ``version`` of a calibration file.
CALIBRATION_FORMAT = "gaitcli-event-calibration"
CALIBRATION_VERSION = 1
#: Fewest matched reference events per side and kind for a calibration (``--min-events`` default).
MIN_EVENTS = 5


def recorded_times(leg: LegKinematics, source: str) -> dict | None:
    """``{(side, kind): times}`` of one reference source of a leg's recording, or None.

    ``file``: the recording's stored events; ``forceplate``: those stored under
    that name, else the events :class:`~gaitcli.events.ForcePlateEvents` finds
    on the leg's force plates (at the analog rate).
    """
    found = (leg.recorded_events or {}).get(source)
    if found is None and source == "forceplate":
        plates = ForcePlateEvents()
        found = plates.event_times(leg.forceplates, leg.feet, leg.time_s) if plates.available(leg) else None
    return found


def reference_times(leg: LegKinematics, source: str | None = None) -> tuple[str, dict[str, np.ndarray]] | None:
    """Reference event times (seconds) of a leg by kind: the file's events, else the force plates'.

    Returns ``(source, {"heel_strike": times, "toe_off": times})`` or None when
    the leg has no reference events.
    """
    for name in (source,) if source else REFERENCE_SOURCES:
        found = recorded_times(leg, name)
        if found and any((leg.side, k) in found for k in KINDS):
            return name, {k: np.asarray(found.get((leg.side, k), np.zeros(0)), dtype=float) for k in KINDS}
    return None


def match_errors(detected_s: np.ndarray, reference_s: np.ndarray, max_lag_s: float) -> np.ndarray:
    """Signed error (detected minus reference, seconds) per reference event; NaN when none within ``max_lag_s``."""
    reference_s = np.asarray(reference_s, dtype=float)
    detected_s = np.asarray(detected_s, dtype=float)
    if detected_s.size == 0:
        return np.full(reference_s.shape, np.nan)
    nearest = detected_s[np.abs(detected_s[None, :] - reference_s[:, None]).argmin(axis=1)]
    err = nearest - reference_s
    return np.where(np.abs(err) <= max_lag_s, err, np.nan)


def event_times(leg: LegKinematics, events: GaitEvents) -> dict[str, np.ndarray]:
    """Detected event times in seconds by kind."""
    return {"heel_strike": leg.time_s[events.heel_strikes], "toe_off": leg.time_s[events.toe_offs]}


def leg_errors(leg: LegKinematics, detector, reference: dict[str, np.ndarray], *, max_lag_s: float,
               window_s: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """Signed errors (s, NaN = missed) of a detector against one leg's reference events, by kind.

    Only reference events with ``start <= time < end`` of ``window_s`` count;
    the detector always sees the whole leg.
    """
    detected = event_times(leg, detector.detect(leg))
    out = {}
    for kind in KINDS:
        times = reference[kind]
        if window_s is not None:
            times = times[(times >= window_s[0]) & (times < window_s[1])]
        out[kind] = match_errors(detected[kind], times, max_lag_s)
    return out


@dataclass(frozen=True)
class ErrorStats:
    """Errors of one detector, side and event kind against reference events (seconds; NaN without events).

    Attributes
    ----------
    n_reference, n_matched : int
        Reference events, and those with a detected event within the lag.
    mean_s, sd_s, mae_s, max_abs_s : float
        Mean (bias; negative = early), SD (``ddof=1``; NaN below 2 events),
        mean absolute and largest absolute error of the matched events.
    """

    n_reference: int
    n_matched: int
    mean_s: float
    sd_s: float
    mae_s: float
    max_abs_s: float

    @classmethod
    def of(cls, errors: np.ndarray) -> "ErrorStats":
        """Statistics of signed errors (NaN = a missed reference event)."""
        e = np.asarray(errors, dtype=float)
        m = e[np.isfinite(e)]
        nan = float("nan")
        return cls(int(e.size), int(m.size), float(m.mean()) if m.size else nan,
                   float(m.std(ddof=1)) if m.size > 1 else nan, float(np.abs(m).mean()) if m.size else nan,
                   float(np.abs(m).max()) if m.size else nan)


@dataclass(frozen=True)
class EventOffset:
    """Time offsets added to one detector's events on one side (seconds), and how many events gave them.

    Attributes
    ----------
    heel_strike_s, toe_off_s : float
        Offset added (minus the mean error on the calibration events).
    n_heel_strikes, n_toe_offs : int
        Matched calibration events; an offset from 0 events is 0.
    sd_heel_strike_s, sd_toe_off_s : float
        SD of the errors about their mean (NaN with fewer than 2 events).
    mae_heel_strike_s, mae_toe_off_s : float
        Mean absolute error before the correction (NaN without events).
    """

    heel_strike_s: float = 0.0
    toe_off_s: float = 0.0
    n_heel_strikes: int = 0
    n_toe_offs: int = 0
    sd_heel_strike_s: float = float("nan")
    sd_toe_off_s: float = float("nan")
    mae_heel_strike_s: float = float("nan")
    mae_toe_off_s: float = float("nan")

    @classmethod
    def from_stats(cls, heel_strike: ErrorStats, toe_off: ErrorStats) -> "EventOffset":
        """The offsets that cancel the mean errors (0 for a kind without matched events)."""
        return cls(
            heel_strike_s=-heel_strike.mean_s if heel_strike.n_matched else 0.0,
            toe_off_s=-toe_off.mean_s if toe_off.n_matched else 0.0,
            n_heel_strikes=heel_strike.n_matched, n_toe_offs=toe_off.n_matched,
            sd_heel_strike_s=heel_strike.sd_s, sd_toe_off_s=toe_off.sd_s,
            mae_heel_strike_s=heel_strike.mae_s, mae_toe_off_s=toe_off.mae_s,
        )

    def to_dict(self) -> dict:
        """Plain JSON types (NaN as None), for storing in a model."""
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: Mapping) -> "EventOffset":
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ValueError
            An unknown or missing field, a count that is not a whole number
            >= 0, an offset beyond :data:`MAX_OFFSET_S`, a negative SD or MAE.
        """
        if not isinstance(d, Mapping):
            fields = ", ".join(f.name for f in dataclasses.fields(cls))
            raise ValueError(f"{str(d)[:40]!r}; expected an object with {fields}")
        names = [f.name for f in dataclasses.fields(cls)]
        if sorted(d) != sorted(names):
            odd = sorted(set(d) ^ set(names))[0]
            raise ValueError(f"{'unknown' if odd in d else 'missing'} field {odd!r}")
        out = {}
        for name in names:
            v = d[name]
            if name.startswith("n_"):
                if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                    raise ValueError(f"{name} {v!r}; expected a whole number >= 0")
            elif v is None and (name.startswith(("sd_", "mae_"))):
                v = float("nan")
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{name} {v!r}; expected a finite number")
            elif name.endswith("_s") and not name.startswith(("sd_", "mae_")) and abs(v) > MAX_OFFSET_S:
                raise ValueError(f"{name} {v!r}; expected at most {MAX_OFFSET_S:g} s either way")
            elif v < 0 and name.startswith(("sd_", "mae_")):
                raise ValueError(f"{name} {v!r}; expected a number >= 0")
            out[name] = v if name.startswith("n_") else float(v)
        return cls(**out)


def side_errors(legs: Iterable[LegKinematics], detector, *, reference: str | None = None, max_lag_s: float = 0.15,
                window_s: tuple[float, float] | None = None) -> dict[tuple[str, str], np.ndarray]:
    """Signed errors (s, NaN = missed) of a detector by (side, kind), pooled over the legs with reference events.

    Legs without reference events (:func:`reference_times`), or on which the
    detector cannot run, are skipped.
    """
    errors: dict[tuple[str, str], list] = {(s, k): [] for s in SIDES for k in KINDS}
    for leg in legs:
        ref = reference_times(leg, reference)
        if ref is None or not detector.available(leg):
            continue
        for kind, err in leg_errors(leg, detector, ref[1], max_lag_s=max_lag_s, window_s=window_s).items():
            errors[(leg.side, kind)].extend(err)
    return {key: np.asarray(v, dtype=float) for key, v in errors.items()}


def calibrate_offsets(
    legs: Iterable[LegKinematics],
    detectors: Mapping[str, object],
    *,
    max_lag_s: float = 0.15,
    source: str | None = None,
    window_s: tuple[float, float] | None = None,
) -> dict[tuple[str, str], EventOffset]:
    """Estimate each detector's bias per side from legs that carry reference events.

    Parameters
    ----------
    legs : iterable of LegKinematics
        Legs with ``recorded_events`` (file or force-plate events); legs
        without them are skipped.
    detectors : mapping of name to detector
        Objects with ``available(leg)`` and ``detect(leg)``; a detector not
        available on a leg is skipped there.
    max_lag_s : float, default=0.15
        Largest |error| counted as a match.
    source : {"file", "forceplate"}, optional
        Reference to use; default the file's events, else the force plates'.
    window_s : (start, end), optional
        Use only reference events with start <= time < end (e.g. one half of a
        trial, to evaluate on the other).

    Returns
    -------
    dict
        ``{(detector name, side): EventOffset}`` for every pair with at least
        one matched reference event.

    Raises
    ------
    GaitUsageError
        No leg has reference events.
    """
    legs = list(legs)
    if not any(reference_times(leg, source) for leg in legs):
        raise GaitUsageError("no file or force-plate events in the calibration files; expected C3D trials with "
                             "Foot Strike/Foot Off events or force plates")
    out = {}
    for name, detector in detectors.items():
        errors = side_errors(legs, detector, reference=source, max_lag_s=max_lag_s, window_s=window_s)
        for side in SIDES:
            stats = [ErrorStats.of(errors[(side, k)]) for k in KINDS]
            if any(st.n_matched for st in stats):
                out[(name, side)] = EventOffset.from_stats(*stats)
    return out


def _spec_text(name: str, params: Mapping[str, Any]) -> str:
    return name + (":" + ",".join(f"{k}={v:g}" for k, v in params.items()) if params else "")


@dataclass(frozen=True)
class EventCalibration:
    """One kinematic detector's measured bias per side, the offsets that remove it, and where it was measured.

    Parameters
    ----------
    detector : str
        The detector's ``--events`` name (``velocity``, ``zeni``, ...).
    params : mapping
        Its ``__init__`` parameters when calibrated (the bias depends on them).
    offsets : mapping of side to EventOffset
        ``left`` and ``right``: offset added (= minus the mean error), number
        of matched events, SD and mean absolute error before correction.
    reference : str
        The reference events used: ``file``, ``forceplate`` or
        ``file+forceplate`` (file events where a trial has them, else its
        force plates).
    max_lag_s : float
        Largest |error| counted as a match.
    window_s : (start, end) or None
        Only reference events in ``[start, end)`` seconds counted (either may
        be infinite; stored as null).
    files : tuple of (path, sha256)
        The calibration trials.
    """

    detector: str
    params: Mapping[str, Any]
    offsets: Mapping[str, EventOffset]
    reference: str
    max_lag_s: float
    window_s: tuple[float, float] | None
    files: tuple[tuple[str, str], ...]

    @property
    def spec(self) -> str:
        """The detector's command-line form, e.g. ``velocity:cutoff_hz=10,...``."""
        return _spec_text(self.detector, self.params)

    def to_dict(self) -> dict:
        """Plain JSON types: the calibration file's content (and what a model stores)."""
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "detector": {"name": self.detector, "params": dict(self.params)},
            "reference": self.reference,
            "max_lag_s": float(self.max_lag_s),
            "window_s": None if self.window_s is None else [float(v) if math.isfinite(v) else None
                                                            for v in self.window_s],
            "sides": {side: self.offsets[side].to_dict() for side in SIDES},
            "files": [{"path": p, "sha256": h} for p, h in self.files],
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> "EventCalibration":
        """Inverse of :meth:`to_dict`, checking every field.

        Raises
        ------
        ValueError
            Naming the first field that is missing, unknown or out of range.
        """
        keys = ("format", "version", "detector", "reference", "max_lag_s", "window_s", "sides", "files")
        if not isinstance(d, Mapping):
            raise ValueError("expected a JSON object")
        if sorted(d) != sorted(keys):
            odd = sorted(set(d) ^ set(keys))[0]
            raise ValueError(f"{'unknown' if odd in d else 'missing'} field {odd!r}")
        if d["format"] != CALIBRATION_FORMAT or d["version"] != CALIBRATION_VERSION:
            raise ValueError(f"format {d['format']!r} version {d['version']!r}; expected {CALIBRATION_FORMAT!r} "
                             f"version {CALIBRATION_VERSION}")
        det = d["detector"]
        if (not isinstance(det, Mapping) or sorted(det) != ["name", "params"] or not isinstance(det["name"], str)
                or not isinstance(det["params"], Mapping)):
            raise ValueError("detector; expected {\"name\": ..., \"params\": {...}}")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
                   for v in det["params"].values()):
            raise ValueError("detector.params; expected finite numbers >= 0")
        if d["reference"] not in ("file", "forceplate", "file+forceplate"):
            raise ValueError(f"reference {d['reference']!r}; expected file, forceplate or file+forceplate")
        lag = d["max_lag_s"]
        if isinstance(lag, bool) or not isinstance(lag, (int, float)) or not 0 < lag <= 1:
            raise ValueError(f"max_lag_s {lag!r}; expected a number in (0, 1]")
        window = d["window_s"]
        if window is not None:
            ok = (isinstance(window, list) and len(window) == 2 and all(
                v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))
                for v in window))
            window = (-math.inf if window[0] is None else float(window[0]),
                      math.inf if window[1] is None else float(window[1])) if ok else None
            if window is None or not window[0] < window[1]:
                raise ValueError(f"window_s {d['window_s']!r}; expected null or [start, end] seconds with start < end "
                                 "(null for an open end)")
        sides = d["sides"]
        if not isinstance(sides, Mapping) or sorted(sides) != list(SIDES):
            raise ValueError("sides; expected left and right")
        offsets = {}
        for side in SIDES:
            try:
                offsets[side] = EventOffset.from_dict(sides[side])
            except ValueError as exc:
                raise ValueError(f"sides.{side}: {exc}") from None
        files = d["files"]
        if not isinstance(files, list) or not files or not all(
                isinstance(f, Mapping) and sorted(f) == ["path", "sha256"] and isinstance(f["path"], str)
                and isinstance(f["sha256"], str) and re.fullmatch(r"[0-9a-f]{64}", f["sha256"]) for f in files):
            raise ValueError("files; expected a non-empty list of {\"path\": ..., \"sha256\": 64 hex digits}")
        return cls(det["name"], dict(det["params"]), offsets, d["reference"], float(lag),
                   window,
                   tuple((f["path"], f["sha256"]) for f in files))

    def summary(self) -> str:
        """One line for messages: ``velocity offsets heel strike +7.7/+11.5 ms, toe-off ... (left/right), 6 trials``."""
        parts = ", ".join(
            f"{label} " + "/".join(f"{1000 * getattr(self.offsets[s], f'{kind}_s'):+.1f}" for s in SIDES) + " ms"
            for kind, label in (("heel_strike", "heel strike"), ("toe_off", "toe-off")))
        return f"{self.detector} offsets {parts} (left/right) from {len(self.files)} trial(s)"

    def bias_words(self) -> str:
        """The measured bias in words: ``heel strikes 7.7 ms early on the left (SD 9.3 ms, 13 events) and ...``."""

        def one(kind: str, side: str) -> str:
            off = self.offsets[side]
            mean_ms = -1000.0 * getattr(off, f"{kind}_s")
            n = getattr(off, f"n_{kind}s")
            sd = 1000.0 * getattr(off, f"sd_{kind}_s")
            when = "off" if abs(mean_ms) < 0.05 else "early" if mean_ms < 0 else "late"
            spread = f"SD {sd:.1f} ms, " if math.isfinite(sd) else ""
            return f"{abs(mean_ms):.1f} ms {when} on the {side} ({spread}{n} events)"

        return "; ".join(f"{label} {one(kind, 'left')} and {one(kind, 'right')}"
                         for kind, label in (("heel_strike", "heel strikes"), ("toe_off", "toe-offs")))


def _check_references(legs: list[LegKinematics], name: str, detector, reference: str | None):
    """Legs by file, and the reference sources they use; every file must have reference events.

    Raises
    ------
    GaitDataError
        A file without reference events.
    GaitUsageError
        The detector cannot run on a leg with reference events.
    """
    sources: set[str] = set()
    by_file: dict[str, list[LegKinematics]] = {}
    for leg in legs:
        by_file.setdefault(leg.path, []).append(leg)
    for path, file_legs in by_file.items():
        refs = [(leg, reference_times(leg, reference)) for leg in file_legs]
        if all(ref is None for _, ref in refs):
            what = {"file": "no events in the file (C3D EVENT section)",
                    "forceplate": "no force-plate events"}.get(reference, "no file or force-plate events")
            raise GaitDataError(f"{what}; measuring --events {name} needs trials with Foot Strike/Foot Off "
                                "events or force plates", file=path)
        for leg, ref in refs:
            if ref is None:
                continue
            if not detector.available(leg):
                from gaitcli.events import NEEDS

                raise GaitUsageError(f"{leg.side}: --events {name} needs {NEEDS.get(name, 'data')}, which this "
                                     "file lacks", file=path)
            sources.add(ref[0])
    return by_file, sources


def calibrate(
    legs: Iterable[LegKinematics],
    name: str,
    detector,
    *,
    reference: str | None = None,
    max_lag_s: float = 0.15,
    window_s: tuple[float, float] | None = None,
    min_events: int = MIN_EVENTS,
) -> tuple[EventCalibration, dict[tuple[str, str], ErrorStats]]:
    """Measure one detector's bias per side and event kind on trials with reference events.

    Stricter than :func:`calibrate_offsets`, for a calibration that will be
    stored and applied: every file must carry reference events, the detector
    must be able to run on every leg, and each side and kind needs at least
    ``min_events`` matched events.

    Parameters
    ----------
    legs : iterable of LegKinematics
        Both legs of each calibration trial (``leg.path`` names the trial).
    name : str
        The detector's ``--events`` name.
    detector : dataclass
        The detector (its parameters are stored with the calibration).
    reference : {"file", "forceplate"}, optional
        Default: each leg's file events, else its force plates.
    max_lag_s, window_s
        As in :func:`calibrate_offsets`.
    min_events : int, default=5
        Fewest matched events per side and kind.

    Returns
    -------
    EventCalibration, dict
        The calibration, and ``{(side, kind): ErrorStats}`` of the uncorrected detector.

    Raises
    ------
    GaitDataError
        A trial without reference events, or too few matched events on a side.
    GaitUsageError
        The detector needs data a trial lacks.
    """
    legs = list(legs)
    by_file, sources = _check_references(legs, name, detector, reference)
    errors = side_errors(legs, detector, reference=reference, max_lag_s=max_lag_s, window_s=window_s)
    stats = {key: ErrorStats.of(v) for key, v in errors.items()}
    for (side, kind), s in stats.items():
        if s.n_matched < min_events:
            raise GaitDataError(
                f"{side} {kind.replace('_', ' ')}: {s.n_matched} of {s.n_reference} reference events matched by "
                f"{name} within {1000 * max_lag_s:g} ms; a calibration needs at least {min_events} per side and "
                "event (give more trials, or --min-events)", file=", ".join(by_file)[:200])
    offsets = {side: EventOffset.from_stats(stats[(side, "heel_strike")], stats[(side, "toe_off")]) for side in SIDES}
    for side, off in offsets.items():
        for kind in KINDS:
            if abs(getattr(off, f"{kind}_s")) > MAX_OFFSET_S:
                raise GaitDataError(f"{side} {kind.replace('_', ' ')}: --events {name} is "
                                    f"{1000 * abs(getattr(off, f'{kind}_s')):.0f} ms off the reference events on "
                                    f"average; expected at most {1000 * MAX_OFFSET_S:g} ms (the detector fails on "
                                    "these trials)", file=", ".join(by_file)[:200])
    params = {f.name: getattr(detector, f.name) for f in dataclasses.fields(detector)}
    cal = EventCalibration(name, params, offsets, "+".join(s for s in REFERENCE_SOURCES if s in sources), max_lag_s,
                           window_s, tuple((p, sha256_file(p)) for p in by_file))
    return cal, stats


#: Columns of the ``gait calibrate-events`` table (:func:`error_rows`).
ERROR_COLUMNS = ("detector", "calibrated", "side", "event", "n_reference", "n_matched", "mean_ms", "sd_ms",
                 "mae_ms", "max_abs_ms", "offset_ms")


def error_rows(name: str, stats: Mapping[tuple[str, str], ErrorStats], offsets: Mapping[str, EventOffset] | None,
               *, calibrated: bool) -> list[dict]:
    """One row per side and kind, in ms (3 decimals; NaN where undefined), with the offset when one was made."""

    def ms(v: float) -> float:
        return round(1000.0 * v, 3) + 0.0 if math.isfinite(v) else math.nan  # + 0.0: no "-0.0"

    return [{"detector": name, "calibrated": calibrated, "side": side, "event": kind, "n_reference": s.n_reference,
             "n_matched": s.n_matched, "mean_ms": ms(s.mean_s), "sd_ms": ms(s.sd_s), "mae_ms": ms(s.mae_s),
             "max_abs_ms": ms(s.max_abs_s),
             "offset_ms": ms(getattr(offsets[side], f"{kind}_s")) if offsets else math.nan}
            for (side, kind), s in stats.items()]


#: Largest calibration file read, bytes.
MAX_CALIBRATION_BYTES = 1 << 20


def read_calibration(path) -> EventCalibration:
    """Read a calibration file written by ``gait calibrate-events``.

    Raises
    ------
    GaitUsageError
        Missing, a directory or not a regular file.
    GaitDataError
        Not JSON, or a field missing, unknown or out of range (named).
    """
    check_input_file(path, "event calibration", MAX_CALIBRATION_BYTES)
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (UnicodeDecodeError, ValueError) as exc:
        raise GaitDataError(f"not JSON ({' '.join(str(exc).split())[:120]}); expected the file written by gait "
                            "calibrate-events", file=str(path)) from None
    except RecursionError:
        raise GaitDataError("JSON nested too deeply; expected the file written by gait calibrate-events",
                            file=str(path)) from None
    try:
        return EventCalibration.from_dict(data)
    except ValueError as exc:
        raise GaitDataError(f"{exc}; expected the file written by gait calibrate-events", file=str(path)) from None


def error_table(legs: Iterable[LegKinematics], detector, *, reference: str | None = None, max_lag_s: float = 0.15,
                window_s: tuple[float, float] | None = None) -> dict[tuple[str, str], ErrorStats]:
    """``{(side, kind): ErrorStats}`` of a detector (corrected or not) on trials with reference events.

    For checking a calibration on trials it was not made from; every file must
    have reference events, as for :func:`calibrate`.
    """
    legs = list(legs)
    _check_references(legs, detector.name, detector, reference)
    errors = side_errors(legs, detector, reference=reference, max_lag_s=max_lag_s, window_s=window_s)
    return {key: ErrorStats.of(v) for key, v in errors.items()}


class _Wrapper:
    """Name and availability of the wrapped ``detector`` (:class:`OffsetEvents`, :class:`CalibratedEvents`)."""

    detector: Any

    @property
    def name(self) -> str:
        return self.detector.name

    def available(self, leg: LegKinematics) -> bool:
        return self.detector.available(leg)


@dataclass(frozen=True)
class OffsetEvents(_Wrapper):
    """A detector whose events are shifted by calibrated offsets (rounded to the nearest frame).

    Parameters
    ----------
    detector : object
        Any detector (``available``, ``detect``, ``name``).
    offsets : mapping of side to EventOffset
        Sides without an entry are left unshifted.
    """

    detector: object
    offsets: Mapping[str, EventOffset]

    def detect(self, leg: LegKinematics) -> GaitEvents:
        events = self.detector.detect(leg)
        off = self.offsets.get(leg.side)
        if off is None:
            return events
        hs = int(round(off.heel_strike_s * leg.rate_hz))
        to = int(round(off.toe_off_s * leg.rate_hz))
        return replace(
            events,
            heel_strikes=shift(events.heel_strikes, hs, leg.n_frames),
            toe_offs=shift(events.toe_offs, to, leg.n_frames),
            offset_frames=events.offset_frames + hs,
        )


@dataclass(frozen=True)
class CalibratedEvents(_Wrapper):
    """A kinematic detector corrected by its :class:`EventCalibration` (what ``--event-calibration`` gives).

    Parameters
    ----------
    detector : dataclass
        The detector; its name and parameters must be the calibration's.
    calibration : EventCalibration

    Raises
    ------
    ValueError
        The calibration is of another detector or other parameters.
    """

    detector: Any
    calibration: EventCalibration

    def __post_init__(self):
        params = {f.name: getattr(self.detector, f.name) for f in dataclasses.fields(self.detector)}
        if self.detector.name != self.calibration.detector or params != dict(self.calibration.params):
            given = _spec_text(self.detector.name, params)
            raise ValueError(f"the calibration is of {self.calibration.spec}, not of {given}")

    def detect(self, leg: LegKinematics) -> GaitEvents:
        return OffsetEvents(self.detector, self.calibration.offsets).detect(leg)
