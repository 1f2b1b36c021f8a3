"""Scenario errors become Python exceptions naming the file and the key."""

import pytest

import grasp_testbed as gt

from conftest import PAPER


def test_bad_scenario_file_names_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace('rest = "upright"', 'rest = "upright"\nwobble = 3'))
    with pytest.raises(gt.ScenarioError) as info:
        gt.Scenario.load(bad)
    text = str(info.value)
    assert str(bad) in text and "wobble" in text
    assert info.value.file == str(bad)
    assert isinstance(info.value, gt.GraspTestbedError)


def test_bad_value_names_the_key(tmp_path):
    bad = tmp_path / "bad_value.toml"
    bad.write_text(PAPER.read_text().replace("views = 200", "views = 0"))
    with pytest.raises(gt.ScenarioError) as info:
        gt.Scenario.load(bad)
    assert str(bad) in str(info.value) and "perception.views" in str(info.value)
    line = 1 + PAPER.read_text().splitlines().index("views = 200")
    assert info.value.key == "perception.views" and info.value.line == line


def test_overrides_as_dict():
    sc = gt.Scenario.load(PAPER, {"trials_per_object": 3, "objects": ["cup"], "perception.noise": "realistic"})
    assert sc.trials_per_object == 3 and sc.objects == ["cup"]
    assert sc.config["perception"]["noise"] == "realistic"
    same = gt.Scenario.load(PAPER, ["trials_per_object=3", 'objects=["cup"]', "perception.noise=realistic"])
    assert same.config == sc.config
    with pytest.raises(gt.ScenarioError) as info:
        gt.Scenario.load(PAPER, {"perception.nois": "x"})
    assert str(PAPER) in str(info.value) and "nois" in str(info.value)
    with pytest.raises(TypeError):
        gt.Scenario.load(PAPER, {"seed": object()})


def test_missing_file():
    with pytest.raises(gt.ScenarioError, match="cannot read scenario"):
        gt.Scenario.load("/nonexistent/scenario.toml")
