"""The report's figures as PNG images (matplotlib, Agg backend, no display needed).

Each function takes the report content and returns a :class:`Plot`; PNGs are
written without a time stamp or software tag, so the same content gives the
same bytes.  Text is never parsed as mathtext (:func:`_plain_text`): a ``$`` in a
subject, session or file name is drawn as a dollar sign, not a formula.
"""

from __future__ import annotations

import functools
import io
import textwrap
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from PIL import Image  # noqa: E402  (installed with matplotlib)

from gaitcli.report import _words  # noqa: E402
from gaitcli.report._content import Assessment, ModelInfo, SubjectSection  # noqa: E402

#: Colour-blind-safe colours (Okabe-Ito): sessions in order, and the phases.
SESSION_COLOURS = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")
PHASE_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")
PHASE_LIMIT = "#6A3D9A"  # dotted per-phase limits of the label
ABOVE = "#B2182B"
BAND = "#D9D9D9"
DPI = 110


@dataclass(frozen=True)
class Plot:
    """One figure of the report.

    Attributes
    ----------
    png : bytes
    alt : str
        Short text alternative.
    caption : str
        What the figure shows, in plain words.
    """

    png: bytes
    alt: str
    caption: str


def _plain_text(plot_fn):
    """Draw (and save) the figure with ``text.parse_math`` off: labels from data are shown as written."""

    @functools.wraps(plot_fn)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context({"text.parse_math": False}):
            return plot_fn(*args, **kwargs)

    return wrapper


def _png(fig: Figure) -> bytes:
    """The figure as an 8-bit palette PNG (about a third of the RGBA size, same look)."""
    raw = io.BytesIO()
    fig.savefig(raw, format="png", dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    image = Image.open(raw).convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=True)
    return out.getvalue()


def _log_axis(ax) -> None:
    """A log-scale y axis whose tick labels are plain numbers (mathtext is off, :func:`_plain_text`)."""
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: _words.num(v)))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def _style(ax) -> None:
    ax.spines[["top", "right"]].set_visible(False)
    ax.grid(True, axis="y", color="#EEEEEE", linewidth=0.8)
    ax.set_axisbelow(True)


@_plain_text
def phase_bars(section: SubjectSection, info: ModelInfo) -> Plot:
    """APD per phase and overall (bars, one per session) over the healthy bands, log scale."""
    assessments = section.assessments
    bands = (*info.bands, info.overall)
    labels = [textwrap.fill(f"{b.phase}: {b.name}", 18) for b in info.bands] + ["overall APD"]  # 2 lines at most
    fig, ax = plt.subplots(figsize=(7.6, 3.6), layout="constrained")
    n = len(assessments)
    width = 0.7 / n
    values = [[*(p.apd for p in a.phases), a.score.apd] for a in assessments]
    everything = ([v for row in values for v in row] + [x for b in bands for x in (*b.values, b.low, b.high)]
                  + [t for a in assessments for t in a.score.apd_phase_threshold])
    finite = [v for v in everything if np.isfinite(v) and v > 0]
    bottom = min(finite) / 3.0
    for i, band in enumerate(bands):
        if np.isfinite(band.sd_log):
            ax.bar(i, band.high - band.low, bottom=band.low, width=0.86, color=BAND, zorder=1,
                   label="healthy range" if i == 0 else None)
        ax.plot(np.full(len(band.values), i - 0.38), band.values, "_", color="#7F7F7F", markersize=7,
                label="healthy subjects (left out)" if i == 0 else None)
    for j, (a, row) in enumerate(zip(assessments, values)):
        x = np.arange(len(bands)) - 0.35 + width * (j + 0.5)
        ax.bar(x, np.asarray(row) - bottom, bottom=bottom, width=width * 0.9,
               color=SESSION_COLOURS[j % len(SESSION_COLOURS)], label=a.title if n > 1 else "this person", zorder=2)
        # the label's limit is the recording's own (matched to its cycles and speed), drawn over its overall bar
        ax.hlines(a.score.threshold, x[-1] - width / 2, x[-1] + width / 2, colors=ABOVE, linestyles="--", zorder=3,
                  label="healthy limit of the recording" if j == 0 else None)
        if a.score.apd_phase_threshold:  # each phase's own limit, which the label uses (gaitcli.labels)
            ax.hlines(a.score.apd_phase_threshold, x[:-1] - width / 2, x[:-1] + width / 2, colors=PHASE_LIMIT,
                      linestyles=":", zorder=3, label="phase limit of the label" if j == 0 else None)
            for xi, v, limit in zip(x[:-1], row[:-1], a.score.apd_phase_threshold):  # the headline's ratio
                ax.annotate(_words.num(limit) + (f" ({v / limit:.1f} x)" if v > limit else ""),
                            (xi + width / 2, limit), xytext=(2, 0), textcoords="offset points", ha="left",
                            va="center", fontsize=6.5, color=PHASE_LIMIT, zorder=4,
                            bbox={"boxstyle": "square,pad=0.1", "facecolor": "white", "alpha": 0.8,
                                  "linewidth": 0})
        limits = [band.high if np.isfinite(band.sd_log) else np.inf for band in bands[:-1]] + [a.score.threshold]
        for xi, v, limit in zip(x, row, limits):
            above = v > limit
            ax.annotate(_words.num(v), (xi, v), xytext=(0, 2), textcoords="offset points", ha="center",
                        va="bottom", fontsize=7.5, color=ABOVE if above else "#222222",
                        fontweight="bold" if above else "normal")
    _log_axis(ax)
    ax.set_ylim(bottom, max(finite) * 3.0)
    ax.set_xticks(range(len(bands)), labels, fontsize=8.5)
    ax.set_ylabel("APD (log scale)")
    fig.legend(fontsize=7.5, ncol=4, loc="outside lower center", frameon=False)
    _style(ax)
    return Plot(
        _png(fig),
        f"APD per phase of {section.subject} {section.side}",
        "APD of each phase of the gait cycle and overall (bars) against the range of healthy people (grey: "
        "mean \u00b1 2 SD on a log scale of the leave-one-subject-out scores of the training cohort, ticks: each "
        "healthy person). Values in bold red lie above the healthy range. Red dashes: the healthy limit of a "
        "recording like this one (the APD's label); dotted: each phase's own limit, which the leg's label uses.",
    )


def _cycle_axis(ax, name: str, *, pad: float = 6.0) -> None:
    """Title, labels and limits of a flexion-over-the-gait-cycle panel."""
    ax.set_title(name, fontsize=10, pad=pad)
    ax.set_xlabel("gait cycle (%), heel strike to heel strike")
    ax.set_ylabel("flexion (deg)")
    ax.set_xlim(0, 100)
    _style(ax)


def _legend_below(fig, ax, *, ncol: int) -> None:
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7.5, ncol=ncol, loc="outside lower center", frameon=False)


def _phase_lines(ax, starts: np.ndarray, colour: str, style: str) -> None:
    for s in starts[1:]:
        if np.isfinite(s):
            ax.axvline(s, color=colour, linestyle=style, linewidth=1.0)


def _deviations(ax, kin, joint: str, edges: list[float]) -> None:
    """The joint's kinematic features as printed deviations from healthy at this cadence (the label's numbers,
    :mod:`gaitcli.labels`): each phase's mean at the foot of its phase, the excursion in the corner; bold red
    beyond the healthy limit."""
    for name, dev, flagged in zip(kin.names, kin.deviation_deg, kin.flagged):
        part, _, what = name.partition(" ")
        if part != joint or not np.isfinite(dev):
            continue
        style = {"color": ABOVE if flagged else "#555555", "fontweight": "bold" if flagged else "normal",
                 "fontsize": 7.5}
        if what == "excursion":
            ax.text(0.02, 0.97, f"excursion {dev:+.0f} deg", ha="left", va="top", transform=ax.transAxes, **style)
            continue
        k = int(what.split()[1])
        if k < len(edges) and np.isfinite(edges[k - 1]) and np.isfinite(edges[k]):
            ax.text(0.5 * (edges[k - 1] + edges[k]), 0.03, f"{dev:+.0f} deg", ha="center", va="bottom",
                    transform=ax.get_xaxis_transform(), **style)


@_plain_text
def curves(a: Assessment, info: ModelInfo, colour: str = SESSION_COLOURS[0]) -> Plot:
    """Hip and knee flexion over the normalised cycle: the person's cycles over the reference band."""
    fig, axes = plt.subplots(1, 2, figsize=(7.6, 3.3), layout="constrained", sharex=True)
    pct = np.linspace(0.0, 100.0, info.curve_mean.shape[0])
    mine = a.score.gait.curves
    own_starts = a.score.gait.mean_phase_starts()
    kin = a.score.kinematics
    band_label = (f"healthy at {kin.cadence_spm:.0f} steps/min \u00b1 SD" if kin is not None
                  else "healthy mean \u00b1 SD")
    for j, (ax, name) in enumerate(zip(axes, ("Hip flexion", "Knee flexion"))):
        m, s = (kin.band.mean[:, j], kin.band.sd[:, j]) if kin is not None else (info.curve_mean[:, j],
                                                                                 info.curve_sd[:, j])
        ax.fill_between(pct, m - s, m + s, color=BAND, label=band_label, linewidth=0)
        ax.plot(pct, m, color="#7F7F7F", linewidth=1.0)
        for c in mine[:, :, j]:
            ax.plot(pct, c, color=colour, linewidth=0.4, alpha=0.35)
        if mine.shape[0]:
            mm, ms = mine[:, :, j].mean(axis=0), mine[:, :, j].std(axis=0, ddof=1) if mine.shape[0] > 1 else 0.0
            ax.fill_between(pct, mm - ms, mm + ms, color=colour, alpha=0.25, linewidth=0)
            ax.plot(pct, mm, color=colour, linewidth=2.0, label="this person mean \u00b1 SD")
        _phase_lines(ax, info.phase_start_pct, "#7F7F7F", ":")
        _phase_lines(ax, own_starts, colour, "--")
        edges = [*own_starts, 100.0]
        top = ax.get_ylim()[1]
        for k in range(len(own_starts)):
            if np.isfinite(edges[k]) and np.isfinite(edges[k + 1]):
                ax.text(0.5 * (edges[k] + edges[k + 1]), top, str(k + 1), ha="center", va="bottom", fontsize=8,
                        color=colour)
        if kin is not None:
            _deviations(ax, kin, name.split()[0].lower(), edges)
        _cycle_axis(ax, name, pad=12)
    _legend_below(fig, axes[0], ncol=2)
    return Plot(
        _png(fig),
        f"Hip and knee flexion of {a.score.subject} {a.score.side} ({a.title})",
        f"Hip and knee flexion over the gait cycle: {mine.shape[0]} cycles of this person (thin lines), their mean "
        "\u00b1 SD (coloured), over "
        + (f"what the healthy reference walks at this person's cadence (each cycle at its own; mean "
           f"{kin.cadence_spm:.0f} steps/min) \u00b1 the spread of a healthy leg about it (grey)"
           + (f"; {kin.cycles_outside} cycles at cadences the reference never walked were not compared"
              if kin.cycles_outside else "") if kin is not None else "the healthy cohort's mean \u00b1 SD (grey)")
        + ". Dashed lines: where this person's phases start (numbers above); dotted grey: the healthy cohort's "
        "phase starts." + (" Printed: this person's mean flexion in each phase and excursion minus healthy at this "
                           "cadence, bold red beyond the healthy limit (the label's reason)." if kin is not None else ""),
    )


@_plain_text
def personal(a: Assessment, info: ModelInfo, colour: str = SESSION_COLOURS[0]) -> Plot:
    """Issue #22: this leg's mean hip and knee curves, the personal healthy curve, and the cohort band."""
    fig, axes = plt.subplots(1, 2, figsize=(7.6, 3.1), layout="constrained", sharex=True)
    pct = np.linspace(0.0, 100.0, info.curve_mean.shape[0])
    own = a.score.gait.curves.mean(axis=0)  # drawn only when there are curves (see _html)
    mine = np.column_stack([np.interp(pct, np.linspace(0.0, 100.0, own.shape[0]), own[:, j]) for j in range(2)])
    ref = a.score.personal.curve_deg
    for j, (ax, name) in enumerate(zip(axes, ("Hip flexion", "Knee flexion"))):
        m, s = info.curve_mean[:, j], info.curve_sd[:, j]
        ax.fill_between(pct, m - s, m + s, color=BAND, label="healthy cohort mean \u00b1 SD", linewidth=0)
        ax.plot(pct, np.interp(pct, np.linspace(0.0, 100.0, ref.shape[0]), ref[:, j]), color="#000000",
                linewidth=1.6, linestyle="--", label="personal healthy reference")
        ax.plot(pct, mine[:, j], color=colour, linewidth=2.0, label="this person (mean)")
        _phase_lines(ax, a.score.gait.mean_phase_starts(), colour, ":")
        _cycle_axis(ax, name)
    _legend_below(fig, axes[0], ncol=3)
    return Plot(
        _png(fig),
        f"Personal healthy reference of {a.score.subject} {a.score.side} ({a.title})",
        "Hip and knee flexion over the gait cycle: this person's mean (coloured), how they would move with a "
        "healthy nullspace policy at their own speed and step (black dashed), and the healthy cohort's mean "
        "\u00b1 SD at the cohort's speed (grey). Dotted lines: where this person's phases start; the reference "
        "restarts from this person's state at each phase start, so it can step there.",
    )


def _field_grid(points: np.ndarray, n: int = 25) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = 0.12 * (hi - lo) + 2.0
    return np.linspace(lo[0] - pad[0], hi[0] + pad[0], n), np.linspace(lo[1] - pad[1], hi[1] + pad[1], n)


@_plain_text
def phase_plane(a: Assessment, info: ModelInfo) -> Plot:
    """The person's cycles in the hip-knee plane over the reference policy's vector field (paper Figs. 4, 11)."""
    curves = a.score.gait.curves  # (n_cycles, 101, 2) hip and knee flexion over the normalised cycle
    hip, knee = curves[:, :, 0].ravel(), curves[:, :, 1].ravel()
    pts = np.column_stack([np.concatenate([hip, info.curve_mean[:, 0]]), np.concatenate([knee, info.curve_mean[:, 1]])])
    gx, gy = _field_grid(pts)
    HH, KK = np.meshgrid(gx, gy)
    states = np.deg2rad(np.column_stack([HH.ravel() - 90.0, -KK.ravel()]))
    u = np.rad2deg(info.policy(states))  # (dq1, dq2) deg/s -> (d hip, d knee) = (dq1, -dq2)
    dh, dk = u[:, 0].reshape(HH.shape), -u[:, 1].reshape(HH.shape)
    fig, ax = plt.subplots(figsize=(7.6, 4.4), layout="constrained")
    ax.streamplot(gx, gy, dh, dk, color="#B8C7D9", linewidth=0.7, density=1.1, arrowsize=0.8, zorder=0)
    pct = np.linspace(0.0, 100.0, curves.shape[1])
    for cycle, starts in zip(curves, a.score.gait.phase_starts_pct):
        h, k = cycle[:, 0], cycle[:, 1]
        ph = 1 + np.sum(pct[:, None] >= np.nan_to_num(starts[1:], nan=np.inf)[None, :], axis=1)
        for p in np.unique(ph):
            idx = np.flatnonzero(ph == p)
            seg = slice(idx[0], min(idx[-1] + 2, h.size))  # join to the next phase's first point
            ax.plot(h[seg], k[seg], color=PHASE_COLOURS[(p - 1) % len(PHASE_COLOURS)], linewidth=0.8, alpha=0.8)
        ax.plot(h[0], k[0], "o", color="#222222", markersize=2.5)
    ax.plot(info.curve_mean[:, 0], info.curve_mean[:, 1], "--", color="#222222", linewidth=1.3,
            label="healthy mean cycle")
    for p, name in enumerate(info.phase_names, start=1):
        ax.plot([], [], color=PHASE_COLOURS[(p - 1) % len(PHASE_COLOURS)], label=f"phase {p}: {name}")
    ax.plot([], [], color="#B8C7D9", label="reference policy \u03c0_ref")
    ax.plot([], [], "o", color="#222222", markersize=2.5, label="heel strike")
    ax.set_xlim(gx[0], gx[-1])
    ax.set_ylim(gy[0], gy[-1])
    ax.set_xlabel("hip flexion (deg)")
    ax.set_ylabel("knee flexion (deg)")
    fig.legend(fontsize=7.5, loc="outside right upper", frameon=False)
    ax.spines[["top", "right"]].set_visible(False)
    return Plot(
        _png(fig),
        f"Phase plane of {a.score.subject} {a.score.side} ({a.title})",
        "Each gait cycle of this person as a path of hip against knee flexion, coloured by phase, over the "
        "healthy reference policy \u03c0_ref (pale streamlines: the direction healthy people's free, "
        "task-independent movement takes at each posture; paper Figs. 4 and 11). Dashed: the healthy mean cycle.",
    )


@_plain_text
def trend(section: SubjectSection, info: ModelInfo) -> Plot:
    """APD with its confidence interval over the sessions, with the healthy range and threshold."""
    fig, ax = plt.subplots(figsize=(7.6, 3.2), layout="constrained")
    x = np.arange(len(section.assessments))
    apd = np.array([a.score.apd for a in section.assessments])
    low = np.array([a.score.apd_ci[0] for a in section.assessments])
    high = np.array([a.score.apd_ci[1] for a in section.assessments])
    if np.isfinite(info.overall.sd_log):
        ax.axhspan(info.overall.low, info.overall.high, color=BAND, zorder=1, label="healthy range")
    limits = np.array([a.score.threshold for a in section.assessments])
    ax.plot(x, limits, "--", color=ABOVE, marker="_", markersize=14, label="healthy limit of each recording")
    ax.errorbar(x, apd, yerr=[apd - low, high - apd], fmt="o-", color=SESSION_COLOURS[0], capsize=4,
                label="APD with 95 % interval")
    for xi, v in zip(x, apd):
        ax.annotate(_words.num(v), (xi, v), xytext=(6, 4), textcoords="offset points", fontsize=8)
    _log_axis(ax)
    span = [*low, *high, *limits] + ([info.overall.low, info.overall.high] if np.isfinite(info.overall.sd_log) else [])
    ax.set_ylim(min(span) / 1.6, max(span) * 1.6)
    ax.set_xticks(x, [a.title for a in section.assessments], fontsize=8.5)
    ax.set_xlim(-0.5, len(x) - 0.5)
    ax.set_ylabel("APD (log scale)")
    fig.legend(fontsize=7.5, ncol=3, loc="outside lower center", frameon=False)
    _style(ax)
    return Plot(
        _png(fig),
        f"APD over sessions of {section.subject} {section.side}",
        "APD of each session (points, with the 95 % bootstrap interval over cycles) against the healthy range "
        "(grey) and each recording's healthy limit, above which gait is labelled abnormal (dashed).",
    )
