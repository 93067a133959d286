"""The README's examples stay true: its scenario file validates and runs."""
from pathlib import Path

import yaml

from monopod_sim import scenario
from monopod_bringup.runner import run

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_scenario_example_validates_and_runs():
    text = README.read_text()
    start = text.index("```yaml\nname: my-run") + len("```yaml\n")
    sc = scenario.from_dict(yaml.safe_load(text[start:text.index("```", start)]))
    assert sc.gravity_mps2 == 3.711 and sc.terrain.max_inclination_deg == 5.0
    result = run(sc.replace(duration_s=3.0))
    assert result.status == "completed" and result.summary["strides"] >= 8
