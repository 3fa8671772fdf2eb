"""Fuzz the MVNX reader and ``gait ingest`` with hypothesis-generated hostile inputs.

Run from the repository root::

    python benchmarks/fuzz_mvnx.py [--examples 10000] [--seed N] [--cli-every 10] [--keep DIR]

Every input (a mutation of a small valid MVNX, see ``tests/fuzz/mvnx_fuzz.py``)
goes through ``read_mvnx`` + ingest + cycles in-process; every ``--cli-every``-th
also through the ``gait ingest`` CLI (typer runner).  The property: success or
a :class:`~gaitcli.errors.GaitError` one-line message naming the file; through
the CLI exit 0/1 and one ``gait: error: <file>: ...`` line, never a traceback
or "internal error".  Failing inputs are copied to ``--keep`` (default
``fuzz-failures/`` in a temporary directory, printed).  Exit status 1 when any
input failed.
"""

from __future__ import annotations

import argparse
import collections
import random
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))
try:
    import gaitcli  # noqa: F401
except ImportError:
    sys.path.insert(0, str(REPO))

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402

from fuzz.mvnx_fuzz import Failure, base_files, check_cli, check_pipeline, mutation  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=None, help="Hypothesis seed (default: random, printed).")
    ap.add_argument("--cli-every", type=int, default=10, help="Also run every N-th input through the CLI (0: never).")
    ap.add_argument("--keep", type=Path, default=None, help="Folder for failing inputs.")
    args = ap.parse_args(argv)
    seed = args.seed if args.seed is not None else random.randrange(2**32)
    work = Path(tempfile.mkdtemp(prefix="gait-fuzz-"))
    keep = args.keep or work / "fuzz-failures"
    bases = base_files(work / "bases")
    counts: collections.Counter = collections.Counter()
    failures: list[str] = []
    from typer.testing import CliRunner

    runner = CliRunner()
    t0 = time.perf_counter()

    @settings(max_examples=args.examples, deadline=None, database=None, phases=(Phase.generate,),
              suppress_health_check=list(HealthCheck))
    @given(mutation(bases))
    def run(case):
        name, data = case
        i = counts["inputs"]
        counts["inputs"] += 1
        path = work / "in" / f"{i:06d}_{name}"[:120]
        if not (path.name.endswith(".mvnx") or path.name.endswith(".mvnx.gz")):
            path = path.with_name(path.name + ".mvnx")
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(data)
        try:
            counts["pipeline_" + check_pipeline(path)] += 1
            if args.cli_every and i % args.cli_every == 0:
                counts["cli_" + check_cli(path, runner)] += 1
        except Failure as exc:
            counts["failures"] += 1
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copy(path, keep / path.name)
            failures.append(str(exc).splitlines()[0][:300])
        path.unlink()
        if counts["inputs"] % 1000 == 0:
            print(f"  {counts['inputs']} inputs, {counts['failures']} failures, "
                  f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

    from hypothesis import seed as hseed

    hseed(seed)(run)()
    elapsed = time.perf_counter() - t0
    print(f"seed {seed}: {counts['inputs']} inputs in {elapsed:.1f} s "
          f"({counts['inputs'] / elapsed:.0f}/s): pipeline ok {counts['pipeline_ok']}, "
          f"GaitError {counts['pipeline_error']}; CLI runs {counts['cli_ok'] + counts['cli_error']} "
          f"(exit 0: {counts['cli_ok']}, exit 1: {counts['cli_error']}); failures {counts['failures']}")
    for line in failures[:50]:
        print("FAIL", line)
    if failures:
        print(f"failing inputs kept in {keep}")
    shutil.rmtree(work / "in", ignore_errors=True)
    if not failures:
        shutil.rmtree(work, ignore_errors=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
