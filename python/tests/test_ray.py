"""Ray sweeps with 2 local workers equal the local run."""

import json

import pytest

ray = pytest.importorskip("ray")

import grasp_testbed as gt  # noqa: E402
import grasp_testbed.ray as gray  # noqa: E402

from conftest import PAPER, strip_timings  # noqa: E402


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_plan_chunks():
    assert gray.plan_chunks(range(5), 2) == [[0, 1, 2], [3, 4]]
    assert gray.plan_chunks(range(2), 8) == [[0], [1]]
    assert sum(gray.plan_chunks(range(10), 3), []) == list(range(10))


def test_ray_trials_equal_local_run(local_ray, small_scenario, tmp_path):
    local = gt.run(small_scenario, perception="oracle", seed=9)
    for chunks in (2, 3):
        out = tmp_path / f"ray{chunks}"
        remote = gray.run_trials(small_scenario, perception="oracle", seed=9, chunks=chunks, out=out)
        assert strip_timings(remote) == strip_timings(local)
        assert strip_timings(gt.load_records(out)) == strip_timings(local)
        assert json.loads((out / "summary.json").read_text()) == gt.summarize(local)


def test_ray_sweep_equals_local_runs(local_ray, tmp_path):
    text = PAPER.read_text() + '\n[sweep]\n"physics.friction" = [[0.8, 0.8], [0.5, 0.5]]\n'
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    scenario = gt.Scenario.load(path, {"trials_per_object": 1, "objects": ["box", "bottle"]})
    results = gray.run_sweep(scenario, perception="oracle", seed=5, chunks=2, out=tmp_path / "out")
    grid = scenario.sweep_grid()
    assert list(results) == [g["label"] for g in grid]
    index = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert [p["dir"] for p in index["points"]] == [g["dir"] for g in grid]
    for g in grid:
        local = gt.run(scenario.with_overrides(g["overrides"]), perception="oracle", seed=5)
        assert strip_timings(results[g["label"]]) == strip_timings(local)
        assert strip_timings(gt.load_records(tmp_path / "out" / g["dir"])) == strip_timings(local)
    frictions = {results[g["label"]][0]["friction"] for g in grid}
    assert len(frictions) == 2
