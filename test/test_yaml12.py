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
