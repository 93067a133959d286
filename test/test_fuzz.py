"""Property-based fuzzing of every file a user hands the CLI (Hypothesis).

Generated scenario documents, CSV terrains and sweep specs -- random types and sizes, NaN and
infinities, duplicate keys, deep nesting, alias bombs, binary bytes, mutations of valid files
-- go through ``monopod run`` / ``monopod sweep`` in process (``cli.main``). Each must either
run (exit 0, or 1 when the robot fails) or be refused with exit 2 on exactly one stderr line,
never a traceback (an exception out of ``cli.main`` fails the test) and within
:data:`TIME_BOUND_S`. Runs are kept tiny (``duration_s`` of at most 0.2 s).

What the fuzzer found is kept in ``fixtures/fuzz_corpus.json`` and replayed by
:func:`test_corpus` on every run.
"""
from __future__ import annotations

import base64
import contextlib
import io
import json
import tempfile
import time
import warnings
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from monopod_tools import cli

CORPUS = Path(__file__).parent / "fixtures" / "fuzz_corpus.json"
TIME_BOUND_S = 60.0
"""Longest one input may take to run or be refused on this (loaded, shared) machine: a hang
guard, not a speed figure."""
FUZZ = settings(max_examples=25, deadline=None, database=None, print_blob=True,
                phases=[Phase.explicit, Phase.generate],  # no shrinking: minutes per failure
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# -- generators ------------------------------------------------------------------------------

SECTIONS = {
    "robot": ["body_mass_kg", "foot_mass_kg", "leg_rest_length_m", "leg_stiffness_N_per_m",
              "leg_damping_Ns_per_m", "torque_limit_Nm"],
    "contact": ["n", "c_a", "impact_end_force_N", "stick_speed_mps", "cell_size_m"],
    "terrain": ["kind", "soil", "max_inclination_deg", "seed", "length_m", "slope_deg",
                "width_m", "depth_m", "path"],
    "initial": ["height_m", "speed_mps"],
    "sensors": ["rate_hz", "force_std_N", "accel_std_mps2"],
    "controller": ["kind", "speed_mps", "clearance_m"],
    "integrator": ["max_stance_s", "rtol"],
    "driver": ["kp_Nm_per_rad", "kd_Nms_per_rad"],
}
TOP = ["name", "gravity", "seed", "duration_s", "commands", "description", "thresholds",
       *SECTIONS]

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -1.0, 1e-9, 0.3, 1.0, 4e5, 1e300, -1e300]))
scalars = st.one_of(floats, st.integers(min_value=-10**30, max_value=10**30), st.booleans(),
                    st.none(), st.text(max_size=20),
                    st.sampled_from(["mars", "Mars", "MOON", "stiff", "Soft", "rough", "csv",
                                     "xmp", "raibert", "open_loop", "jupiter", ""]))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)


@st.composite
def scenario_documents(draw) -> dict:
    """A scenario mapping: known keys with random (often wrong) values, a tiny duration."""
    doc: dict = {"duration_s": draw(st.sampled_from([0.05, 0.1, 0.2]))}
    for key in draw(st.lists(st.sampled_from(TOP), max_size=5, unique=True)):
        if key in SECTIONS and draw(st.booleans()):
            doc[key] = {k: draw(values) for k in draw(st.lists(
                st.sampled_from(SECTIONS[key] + ["bogus"]), max_size=3, unique=True))}
        elif key == "commands" and draw(st.booleans()):
            doc[key] = [{"t_s": draw(floats), "speed_mps": draw(floats)}
                        for _ in range(draw(st.integers(0, 3)))]
        elif key != "duration_s" or draw(st.integers(0, 9)) == 0:
            doc[key] = draw(values)
    return doc


def _bomb(key: str, levels: int, width: int) -> str:
    """``key:`` holding a "billion laughs": ``width ** levels`` nodes from a few lines."""
    items = ["&a0 [lol]"] + [f"&a{i} [{', '.join([f'*a{i - 1}'] * width)}]"
                             for i in range(1, levels)]
    return f"{key}: [{', '.join(items)}]\n"


@st.composite
def scenario_texts(draw) -> bytes:
    """YAML bytes of a scenario document, sometimes mutated into hostile input."""
    text = yaml.safe_dump(draw(scenario_documents()), sort_keys=False)
    mutation = draw(st.sampled_from(["none", "none", "duplicate", "deep", "bomb", "binary",
                                     "cut", "tab"]))
    if mutation == "duplicate" and text.strip():
        line = draw(st.sampled_from(text.splitlines()))
        text = text + line + "\n"
    elif mutation == "deep":
        depth = draw(st.sampled_from([5, 99, 101, 5000, 100_000]))
        key = draw(st.sampled_from(["gravity", "commands", "robot", "description"]))
        opener, closer = draw(st.sampled_from([("[", "]"), ("{a: ", "}")]))
        text = f"{key}: {opener * depth}1{closer * depth}\n" + text
    elif mutation == "bomb":
        key = draw(st.sampled_from(["gravity", "commands", "description"]))
        text = _bomb(key, draw(st.integers(2, 9)), draw(st.integers(2, 9))) + text
    elif mutation == "binary":
        return draw(st.binary(min_size=1, max_size=2000))
    elif mutation == "cut":
        text = text[:draw(st.integers(0, len(text)))]
    elif mutation == "tab":
        text = text.replace("  ", "\t")
    return text.encode()


@st.composite
def csv_terrains(draw) -> bytes:
    """A CSV terrain: header and rows of random numbers, text, NaN/inf, huge spans."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=500))
    columns = draw(st.sampled_from([["x", "y"], ["x", "y", "k_g"], ["y", "x"],
                                    ["x", "y", "mu_s", "mu_c"], ["x"], ["x", "y", "x"],
                                    ["x", "y", "colour"]]))
    cell = st.one_of(st.floats(-20, 20).map(repr), st.sampled_from(
        ["nan", "inf", "-inf", "abc", "", "1e9", "-1e9", "0.5", "4e5", "1,2"]))
    rows = []
    x = draw(st.floats(-3, 0))
    for _ in range(draw(st.integers(0, 30))):
        x += draw(st.sampled_from([0.5, 1.0, 0.0, -1.0, 1e9]))
        row = [draw(cell) for _ in columns]
        if "x" in columns and draw(st.booleans()):
            row[columns.index("x")] = repr(x)
        rows.append(",".join(row))
    return ("\n".join([",".join(columns), *rows]) + "\n").encode()


@st.composite
def sweep_specs(draw) -> bytes:
    """A sweep spec over a tiny base run: few-point grids, or ones far beyond the bound."""
    axis = st.one_of(
        st.lists(st.one_of(floats, st.sampled_from(["mars", "moon", "stiff"])), min_size=0,
                 max_size=3),
        st.fixed_dictionaries({"start": floats, "stop": floats,
                               "num": st.sampled_from([1, 2, 0, -1, 10**5 + 1, 10**9, 1.5])}),
        values)
    spec = {"base": draw(st.sampled_from(["flat-stiff", "no-such-preset", 3, None])),
            "set": {"duration_s": 0.05},
            "grid": draw(st.dictionaries(st.sampled_from(
                ["gravity", "terrain.soil", "robot.body_mass_kg", "initial", "a.b", "seed"]),
                axis, max_size=3))}
    if draw(st.booleans()):
        spec[draw(st.sampled_from(["window_m", "out", "set", "bogus"]))] = draw(values)
    text = yaml.safe_dump(spec, sort_keys=False)
    if draw(st.integers(0, 4)) == 0:
        text += draw(st.sampled_from(["grid: {gravity: [1.0]}\n", _bomb("grid", 9, 9)]))
    return text.encode()


# -- the property ----------------------------------------------------------------------------

def _check(kind: str, data: bytes, csv: bytes | None = None) -> None:
    """Run ``data`` as a ``kind`` file through the CLI: it runs, or exit 2 on one line."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / ("spec.yaml" if kind == "sweep" else "scenario.yaml")
        out = tmp / "out"
        if kind == "csv":
            (tmp / "t.csv").write_bytes(data)
            data = (f"duration_s: 0.1\nterrain: {{kind: csv, path: {tmp / 't.csv'}}}\n"
                    .encode())
        path.write_bytes(data)
        argv = (["sweep", str(path), "--workers", "1", "--no-progress", "--out",
                 str(out / "t.csv")] if kind == "sweep" else ["run", str(path), "--out", str(out)])
        err, std = io.StringIO(), io.StringIO()
        start = time.monotonic()
        # Warnings go to stderr outside pytest: extra lines after a one-line refusal.
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std), \
                warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            code = cli.main(argv)
        took = time.monotonic() - start
    lines = err.getvalue().strip().splitlines()
    assert "Traceback" not in err.getvalue() + std.getvalue(), err.getvalue()
    assert took < TIME_BOUND_S, f"{kind} took {took:.1f} s"
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith(f"monopod {argv[0]}: "), err.getvalue()
        assert not caught, [str(w.message) for w in caught]
        assert not out.exists()
    else:
        assert code in (0, 1), (code, err.getvalue())


@FUZZ
@given(scenario_texts())
def test_scenario_documents(text):
    _check("scenario", text)


@FUZZ
@given(csv_terrains())
def test_csv_terrains(text):
    _check("csv", text)


@FUZZ
@given(sweep_specs())
def test_sweep_specs(text):
    _check("sweep", text)


def _corpus() -> list[dict]:
    return json.loads(CORPUS.read_text())


@pytest.mark.parametrize("case", _corpus(), ids=[c["id"] for c in _corpus()])
def test_corpus(case):
    """Every input the fuzzer once broke the CLI with: refused on one line now (or runs)."""
    data = (base64.b64decode(case["base64"]) if "base64" in case else case["text"].encode())
    _check(case["kind"], data)
