"""Settings declared once (issue #32): what the command line accepts is what a model file may hold.

Every declared range of :mod:`gaitcli.settings` is walked at its bounds and just past them, through the
three places that use it: the command line's option check (a usage error naming the option), the dataclass and
the model file's state check.
"""

from __future__ import annotations

import copy

import pytest
from typer.testing import CliRunner

from gaitcli.cli import app
from gaitcli.cycles import CycleBounds
from gaitcli.dataset import InputFile
from gaitcli.kinematics import DerivativeFilter
from gaitcli.learning import Step1Options
from gaitcli.model import ModelFieldError, ReferenceModel, validate_state
from gaitcli.pipeline import Pipeline
from gaitcli.samples import collect_samples
from gaitcli.settings import CYCLE_S, EVENT_OFFSET_FRAMES, SG_ORDER, SG_WINDOW_S, Range, declared
from gaitcli.simulate import simulate_dataset

#: (range, command-line option, model field path, dataclass and field)
USES = (
    (SG_WINDOW_S, "--sg-window-s", "params.pipeline.derivative.window_s", DerivativeFilter, "window_s"),
    (SG_ORDER, "--sg-order", "params.pipeline.derivative.order", DerivativeFilter, "order"),
    (CYCLE_S, "--max-cycle-s", "params.pipeline.bounds.max_s", CycleBounds, "max_s"),
    (EVENT_OFFSET_FRAMES, "--event-offset", "params.pipeline.event_offset_frames", Pipeline, "event_offset_frames"),
)


def _inside_and_outside(rng: Range) -> tuple[list, list]:
    step = 1 if rng.integer else 1e-6 * max(1.0, abs(rng.hi))
    inside = [rng.hi] + ([rng.lo] if not rng.open_lo else [rng.lo + step])
    outside = [rng.hi + step] + [rng.lo if rng.open_lo else rng.lo - step]
    return inside, outside


@pytest.fixture(scope="module")
def meta(tmp_path_factory):
    root = tmp_path_factory.mktemp("settings")
    ref = simulate_dataset(root / "ref", subjects=["S1", "S2", "S3"], cadences=(100,), n_cycles=5, seed=1,
                           noise_sd=0.5)
    model = ReferenceModel(step1=Step1Options(n_rbf=(10,)), n_rbf_step2=20, side="left")
    legs = [lc for p in ref for lc in model.pipeline.analyse_file(InputFile(p, p.parent.name), "left")]
    return model.fit(collect_samples(legs)).to_state()


def _with(meta: dict, path: str, value) -> dict:
    out = copy.deepcopy(meta)
    *head, last = path.split(".")
    node = out
    for key in head:
        node = node[key]
    node[last] = value
    if path.endswith("bounds.max_s"):  # keep min_s below the bound walked
        node["min_s"] = min(node["min_s"], value / 2) if value > 0 else node["min_s"]
    return out


def test_every_setting_of_an_analysis_dataclass_is_declared_here():
    walked = {(cls, name) for _, _, _, cls, name in USES}
    for cls in (DerivativeFilter, CycleBounds, Pipeline):
        for name in declared(cls):
            assert (cls, name) in walked or (cls, name) == (CycleBounds, "min_s"), (cls, name)


@pytest.mark.parametrize("rng, option, path, cls, name", USES, ids=[u[1] for u in USES])
def test_command_line_dataclass_and_model_file_agree(meta, tmp_path, rng, option, path, cls, name):
    state, arrays = meta
    inside, outside = _inside_and_outside(rng)
    runner = CliRunner()
    for value in inside + outside:
        ok = value in inside
        run = runner.invoke(app, ["train", str(tmp_path / "none"), "-o", str(tmp_path / "m.gaitref"),
                                  option, str(value)])
        refused = run.exit_code == 2 and f"Invalid value for '{option}'" in run.output
        assert refused != ok, (option, value, run.output)
        try:
            validate_state(_with(state, path, value), arrays)
            loads = True
        except ModelFieldError as exc:
            loads = False
            assert exc.field == path
        assert loads == ok, (path, value)
        kwargs = {name: value} | ({"min_s": min(0.6, value / 2)} if cls is CycleBounds and value > 0 else {})
        try:
            cls(**kwargs)
            built = True
        except ValueError:
            built = False
        assert built == ok, (cls, name, value)


def test_the_highest_order_trains_a_model_that_loads(tmp_path):
    ref = simulate_dataset(tmp_path / "ref", subjects=["S1", "S2", "S3"], cadences=(100,), n_cycles=5, seed=2,
                           noise_sd=0.5)
    run = CliRunner().invoke(app, ["train", str(tmp_path / "ref"), "-o", str(tmp_path / "m.gaitref"),
                                   "--sg-order", str(int(SG_ORDER.hi)), "--sg-window-s", "0.2", "--side", "left"])
    assert run.exit_code == 0, run.output
    assert ReferenceModel.load(tmp_path / "m.gaitref").pipeline.derivative.order == SG_ORDER.hi
