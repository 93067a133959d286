"""The shared YAML loader reads YAML 1.2 floats in every file we load."""
import math

import pytest
import yaml

from monopod_msgs_py import yaml12


@pytest.mark.parametrize("text, value", [
    ("4e5", 4e5), ("1e-4", 1e-4), ("-3E2", -300.0), ("+1e3", 1000.0), (".5e1", 5.0),
    ("4.0e+5", 4e5), ("1.5", 1.5), ("1.", 1.0), (".inf", math.inf), ("-.Inf", -math.inf),
])
def test_floats(text, value):
    got = yaml12.load(f"x: {text}")["x"]
    assert isinstance(got, float) and got == value
    # the point of the module: PyYAML alone reads the exponent forms as strings
    if "e" in text.lower() and "." not in text:
        assert isinstance(yaml.safe_load(f"x: {text}")["x"], str)


def test_nan_and_non_floats_unchanged():
    assert math.isnan(yaml12.load("x: .nan")["x"])
    data = yaml12.load("a: 12\nb: 1_000\nc: 0x1f\nd: '4e5'\ne: 1.2.3\nf: e5\ng: true\nh: ~")
    assert data == {"a": 12, "b": 1000, "c": 31, "d": "4e5", "e": "1.2.3", "f": "e5",
                    "g": True, "h": None}
    assert type(data["a"]) is int


def test_safe_loader_not_modified():
    assert yaml.safe_load("x: 4e5") == {"x": "4e5"}
    with pytest.raises(yaml.YAMLError):
        yaml12.load("x: !!python/object:os.system ls")


def test_binary_is_a_yaml_error(tmp_path):
    path = tmp_path / "b.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff")
    with pytest.raises(yaml.YAMLError):
        yaml12.load_file(path)


def test_scenario_and_sweep_accept_exponent_floats(tmp_path):
    from monopod_sim import scenario
    from monopod_tools import sweep
    path = tmp_path / "s.yaml"
    path.write_text("terrain: {kind: flat, soil: {k_g: 4e5, mu_s: 0.7, mu_c: 0.6, a: 0, beta: 1}}\n"
                    "contact: {stick_speed_mps: 1e-4}\n")
    sc = scenario.load(path)
    assert sc.to_dict()["terrain"]["soil"]["k_g"] == 4e5
    assert sc.to_dict()["contact"]["stick_speed_mps"] == 1e-4
    spec = tmp_path / "sweep.yaml"
    spec.write_text(f"base: {path}\ngrid: {{terrain.soil.k_g: [2e5, 4e5]}}\n")
    assert sweep.load_spec(spec).grid["terrain.soil.k_g"] == [2e5, 4e5]


def test_binary_scenario_is_one_line_error(tmp_path):
    from monopod_sim import scenario
    path = tmp_path / "s.yaml"
    path.write_bytes(bytes(range(256)))
    with pytest.raises(scenario.ScenarioError, match="invalid YAML") as err:
        scenario.load(path)
    assert "\n" not in str(err.value)


# -- bounds ----------------------------------------------------------------------------------

@pytest.mark.parametrize("style", ["flow", "block"])
def test_depth_bound_is_exact(style):
    def doc(depth):
        if style == "flow":
            return "[" * depth + "1" + "]" * depth
        return "".join("  " * i + "-\n" for i in range(depth - 1)) + "  " * (depth - 1) + "- 1\n"
    assert yaml12.load(doc(yaml12.MAX_DEPTH)) is not None
    with pytest.raises(yaml12.InputError, match="nested deeper than 100 levels"):
        yaml12.load(doc(yaml12.MAX_DEPTH + 1))


def test_aliases_within_the_bound_expand():
    text = "base: &b {k_g: 4e5, mu_s: 0.7}\nsoils: [*b, *b, *b]\n"
    assert yaml12.load(text)["soils"] == [{"k_g": 4e5, "mu_s": 0.7}] * 3
    wide = "a: &a [" + ", ".join(["1"] * 1000) + "]\nb: [" + ", ".join(["*a"] * 99) + "]\n"
    assert len(yaml12.load(wide)["b"]) == 99            # 99,000 nodes added: accepted
    with pytest.raises(yaml12.InputError, match="aliases expand the document by 1.01e\\+05"):
        yaml12.load(wide.replace("*a]", "*a, *a, *a]"))


def test_duplicate_key_names_both_lines():
    with pytest.raises(yaml12.InputError) as err:
        yaml12.load("a: 1\nb:\n  c: 2\n  d: 3\n  c: 4\n")
    assert str(err.value) == ("line 5: duplicate key 'c' (first at line 3; a key may appear once "
                              "per mapping)")
    assert yaml12.load("a: &a {x: 1}\nb: {<<: *a, x: 2}\n")["b"] == {"x": 2}


def test_errors_are_one_line():
    for text in ["a: [1, 2", "a: b: c", "\t- x", "a: 2001-13-45", "a: &x [*x]", "- a\nb: 1"]:
        with pytest.raises(yaml12.InputError) as err:
            yaml12.load(text)
        assert "\n" not in str(err.value) and str(err.value)


def test_size_is_checked_before_reading(tmp_path, monkeypatch):
    path = tmp_path / "big.yaml"
    path.write_text("".join(f"a{i}: 1\n" for i in range(100)))
    assert len(yaml12.load_file(path)) == 100
    monkeypatch.setattr(yaml12, "MAX_FILE_BYTES", 100)
    with pytest.raises(yaml12.InputError, match="YAML file is 0.00069 MB; at most 0.0001 MB"):
        yaml12.load_file(path)
