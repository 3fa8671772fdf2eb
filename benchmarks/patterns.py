"""Pathological gait patterns through the whole CLI: cycles, phase rules, APD, label, template differences.

    python benchmarks/patterns.py [--out docs/validation.md] [--seed 0] [--model MODEL] [--quick]
    python benchmarks/patterns.py --check

``--check`` is the acceptance matrix of the simulated patterns (the slow part of ``tests/test_patterns.py``):
every pattern at severity 0.3 and 1.0, subject S3, seeds 11 (one trial at 119 spm), 12 and 13 (119 and 140 spm),
7 cycles; every leg must have at least 5 accepted cycles, each with all three phases.  It prints one line per
case and exits 1 if any leg fails.

1. ``gait train gaitcli/sample_data/reference`` (healthy S1-S5, linear policy, five cadences), unless ``--model``.
2. For every pattern of ``gaitcli.sim_patterns`` at severity 0.3 (mild) and 1.0 (severe), and for the healthy
   walker (control): ``gait simulate`` of the held-out subjects S6 and S7 (leg lengths not in the reference;
   the patterns were tuned on S3 with seeds 1-3) at 106, 119 and 140 spm, 7 cycles, then ``gait score``.
3. Cycles and the rule that set each phase boundary come from the same pipeline (``gaitcli.pipeline``).

Writes (replaces) the section ``## Gait patterns`` of ``--out`` and keeps the rest of the file.  A method
"flags" a leg when its difference exceeds the largest value among the healthy controls (S6 and S7, both
legs): the same rule for the APD and for the linear and RBF template differences, so the three columns
are comparable; the APD's own label uses the recording's healthy limit.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

NAN = float("nan")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gaitcli.dataset import InputFile  # noqa: E402
from gaitcli.pipeline import Pipeline  # noqa: E402
from gaitcli.sim_patterns import PATTERNS  # noqa: E402

HEADING = "## Gait patterns: cycles, phase rules and scores"
SUBJECTS = ("S6", "S7")
CADENCES = (106, 119, 140)
SEVERITIES = (0.3, 1.0)


def gait(*args: str) -> str:
    """Run ``python -m gaitcli ARGS`` and return its stdout (raises on a non-zero exit)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-m", "gaitcli", *args], capture_output=True, text=True, env=env)
    if res.returncode != 0:
        raise RuntimeError(f"gait {' '.join(args)}: exit {res.returncode}: {res.stderr.strip()[-400:]}")
    return res.stdout


def leg_counts(path: Path) -> dict[str, dict]:
    """Per side of one trial: candidate and accepted cycles, and the rule counts of boundaries 1 and 2."""
    item = InputFile(path, path.parent.name)
    out = {}
    for lc in Pipeline().analyse_file(item, "both"):
        leg = lc.leg
        out[leg.side] = {"n": len(lc.cycles), "accepted": len(lc.phased),
                         "b1": Counter(pc.rules[0] for pc in lc.phased), "b2": Counter(pc.rules[1] for pc in lc.phased)}
    return out


def cycles_and_rules(folder: Path) -> dict[tuple[str, str], dict]:
    """:func:`leg_counts` summed over the trials of ``folder`` per (subject, side)."""
    out: dict[tuple[str, str], dict] = {}
    for path in sorted(folder.rglob("*.mvnx")):
        for side, c in leg_counts(path).items():
            row = out.setdefault((path.parent.name, side), {"n": 0, "accepted": 0, "b1": Counter(), "b2": Counter()})
            for key in c:
                row[key] += c[key]
    return out


def run_case(model: Path, work: Path, pattern: str, severity: float, seed: int) -> list[dict]:
    """Simulate, score and count one pattern and severity; one dict per subject and side."""
    folder = work / f"{pattern.replace(':', '_')}_{severity:g}"
    gait("simulate", str(folder), "--subjects", ",".join(SUBJECTS), "--cadences", ",".join(map(str, CADENCES)),
         "--cycles", "7", "--pattern", pattern, "--severity", str(severity), "--seed", str(seed))  # fmt: skip
    scores = [json.loads(line) for line in gait("score", str(model), str(folder), "--format", "json").splitlines()]
    counts = cycles_and_rules(folder)
    rows = []
    for s in scores:
        c = counts[(s["subject"], s["side"])]
        rows.append({"pattern": pattern, "severity": severity, "subject": s["subject"], "side": s["side"],
                     "cycles": f"{c['accepted']}/{c['n']}", "b1": dict(c["b1"]), "b2": dict(c["b2"]),
                     "apd": s.get("apd", NAN), "z": s.get("z", NAN), "label": s["label"],
                     "linear": s.get("baselines", {}).get("linear", NAN), "rbf": s.get("baselines", {}).get("rbf", NAN)})  # fmt: skip
    return rows


def rules_text(counts: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1])) or "-"


def section(rows: list[dict], command: str, wall_s: float) -> str:
    control = [r for r in rows if r["pattern"] == "healthy"]
    limit = {m: max(r[m] for r in control) for m in ("apd", "linear", "rbf")}  # controls are all scored
    lines = [
        HEADING, "",
        f"Generated by `benchmarks/patterns.py` (do not edit by hand; this section is rewritten).  Command: `{command}`"
        f" (wall time {wall_s / 60:.1f} min).", "",
        "Reference model: `gait train gaitcli/sample_data/reference` (healthy S1-S5, five cadences).  Each row is one leg of a "
        "held-out subject (S6, S7: leg lengths outside the reference; the patterns were tuned on S3, seeds 1-3) "
        f"simulated with `gait simulate --pattern P --severity S` at {', '.join(map(str, CADENCES))} spm, 7 cycles "
        "per trial, and scored with `gait score`.  *cycles*: accepted / candidate cycles over the three trials.  "
        "*phase 1 end* and *phase 2 end*: how many accepted cycles had each boundary set by Table II or by a "
        "fallback (`gaitcli/phases.py`).  *APD*, *z*, *label*: `gait score` (label above the healthy "
        "limit of each recording).  *linear*, *RBF*: the Eq. (3) template differences.  A value is **bold** (flagged) when it "
        "exceeds the largest value among the healthy controls (first rows): APD > "
        f"{limit['apd']:.3g}, linear > {limit['linear']:.3g}, RBF > {limit['rbf']:.3g}.  `slow` also changes the "
        "cadence (x 0.72 - 0.27 severity); `hemiparetic` changes the left leg only.  A leg with fewer than 3 cycles "
        "per phase at the reference's speeds is *not assessable* (no APD, no templates): the healthy APD at "
        "speeds the reference never walked is unknown (issue 18).", "",
        "| pattern | severity | subject | side | cycles | phase 1 end | phase 2 end | APD | z | label | linear | RBF |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def z_text(z):
        return "-" if math.isnan(z) else f"{z:.2f}"

    def cell(r, m):
        if math.isnan(r[m]):  # a not-assessable row has no APD (nor templates)
            return "-"
        text = f"{r[m]:.3g}"
        return f"**{text}**" if r["pattern"] != "healthy" and r[m] > limit[m] else text

    for r in rows:
        sev = "-" if r["pattern"] == "healthy" else f"{r['severity']:g}"
        lines.append(f"| {r['pattern']} | {sev} | {r['subject']} | {r['side']} | {r['cycles']} | {rules_text(r['b1'])} | "
                     f"{rules_text(r['b2'])} | {cell(r, 'apd')} | {z_text(r['z'])} | {r['label']} | {cell(r, 'linear')} | "
                     f"{cell(r, 'rbf')} |")  # fmt: skip
    patho = [r for r in rows if r["pattern"] != "healthy"]
    lines += ["", "Legs flagged, of the pathological legs of each pattern (severity 0.3 / 1.0; hemiparetic: the "
              "affected left leg only):", "",
              "| pattern | APD label abnormal | APD > controls | linear > controls | RBF > controls |", "|---|---|---|---|---|"]
    for name in [p for p in PATTERNS if p != "healthy"]:
        cells = []
        for test in (lambda r: r["label"] == "abnormal", lambda r: r["apd"] > limit["apd"],
                     lambda r: r["linear"] > limit["linear"], lambda r: r["rbf"] > limit["rbf"]):  # fmt: skip
            per = []
            for sev in SEVERITIES:
                legs = [r for r in patho if r["pattern"] == name and r["severity"] == sev
                        and (name != "hemiparetic" or r["side"] == "left")]  # fmt: skip
                na = sum(r["label"] == "not assessable" for r in legs)
                per.append(f"{sum(map(test, legs))}/{len(legs)}" + (f" ({na} not assessable)" if na else ""))
            cells.append(" / ".join(per))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_section(out: Path, text: str) -> None:
    """Replace (or append) the section ``HEADING`` of ``out``, up to the next ``## `` heading."""
    old = out.read_text() if out.exists() else ""
    if HEADING in old:
        head, rest = old.split(HEADING, 1)
        nxt = rest.find("\n## ")
        tail = rest[nxt + 1 :] if nxt >= 0 else ""
        new = head + text + ("\n" + tail if tail else "")
    else:
        new = old.rstrip("\n") + "\n\n" + text if old else text
    out.write_text(new)


def check() -> bool:
    """The acceptance matrix of ``--check``; True when every leg passes."""
    from gaitcli.sim_patterns import parse_pattern
    from gaitcli.simulate import simulate_dataset

    ok = True
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        for name in [p for p in PATTERNS if p != "healthy"] + ["hemiparetic:right"]:
            for severity in SEVERITIES:
                pattern = parse_pattern(name, severity)
                worst, rules = None, Counter()
                for seed, cadences in ((11, (119,)), (12, (119, 140)), (13, (119, 140))):
                    folder = Path(tmp) / f"{name}_{severity}_{seed}"
                    simulate_dataset(folder, subjects=["S3"], cadences=cadences, n_cycles=7, seed=seed, pattern=pattern)
                    for path in sorted(folder.rglob("*.mvnx")):
                        for c in leg_counts(path).values():
                            worst = c["accepted"] if worst is None else min(worst, c["accepted"])
                            rules.update({f"1:{k}": v for k, v in c["b1"].items()})
                            rules.update({f"2:{k}": v for k, v in c["b2"].items()})
                passed = worst is not None and worst >= 5
                ok &= passed
                print(f"{name:18s} {severity:3g}: fewest accepted cycles of a leg {worst} "
                      f"{'ok' if passed else 'FAIL'}; rules {dict(rules)} ({time.time() - t0:.0f} s)", flush=True)
    return ok


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "validation.md"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model", default=None, help="an existing .gaitref (default: train on gaitcli/sample_data/reference)")
    ap.add_argument("--quick", action="store_true", help="severe only, crouch/equinus/hemiparetic")
    ap.add_argument("--check", action="store_true", help="run the acceptance matrix instead (see above)")
    args = ap.parse_args(argv)
    if args.check:
        sys.exit(0 if check() else 1)
    t0 = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        model = Path(args.model) if args.model else work / "reference.gaitref"
        if not args.model:
            gait("train", str(ROOT / "gaitcli" / "sample_data" / "reference"), "-o", str(model))
        cases = [("healthy", 0.0)] + [(p, s) for p in PATTERNS if p != "healthy" for s in SEVERITIES]
        if args.quick:
            cases = [c for c in cases if c[0] in ("healthy", "crouch", "equinus", "hemiparetic") and c[1] != 0.3]
        rows = []
        for pattern, severity in cases:
            rows += run_case(model, work, pattern, severity, args.seed)
            print(f"{pattern} {severity:g}: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    command = "python benchmarks/patterns.py" + (f" --seed {args.seed}" if args.seed else "") + (" --quick" if args.quick else "")
    write_section(Path(args.out), section(rows, command, time.time() - t0))


if __name__ == "__main__":
    main()
