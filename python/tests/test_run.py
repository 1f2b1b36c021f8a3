"""run() returns the records of the CLI's trials.jsonl, whatever the thread count or split."""

import json
import os
import subprocess
import sys

import pytest

import grasp_testbed as gt

from conftest import PAPER, SMALL, strip_timings

SEED = 7


def read_jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.fixture(scope="module")
def cli_run(cli, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli")
    sets = ["--set", "trials_per_object=2", "--set", 'objects=["box","bottle"]']
    subprocess.run(
        [str(cli), "run", str(PAPER), *sets, "--perception", "estimated", "--seed", str(SEED), "--out", str(out), "--quiet"],
        check=True,
        capture_output=True,
    )
    return out


def test_run_equals_cli_trials_jsonl(small_scenario, cli_run, tmp_path):
    seen = []
    records = gt.run(small_scenario, perception="estimated", seed=SEED, out=tmp_path / "py", progress=seen.append)
    cli_records = read_jsonl(cli_run / "trials.jsonl")
    assert len(records) == 4 and [r["trial"] for r in records] == [0, 1, 2, 3]
    assert strip_timings(records) == strip_timings(cli_records)
    # The folder written from Python is the CLI's, line for line.
    assert strip_timings(read_jsonl(tmp_path / "py" / "trials.jsonl")) == strip_timings(cli_records)
    py_manifest = json.loads((tmp_path / "py" / "run.json").read_text())
    cli_manifest = json.loads((cli_run / "run.json").read_text())
    for key in ("config", "seed", "perception", "trials_per_object", "objects", "grasp"):
        assert py_manifest[key] == cli_manifest[key], key
    assert json.loads((tmp_path / "py" / "summary.json").read_text()) == json.loads(
        (cli_run / "summary.json").read_text()
    )
    # The progress callback saw every record, as dicts equal to the returned ones.
    assert sorted(strip_timings(seen), key=lambda r: r["trial"]) == strip_timings(records)
    # An existing folder is refused (as the CLI), overwrite replaces it.
    with pytest.raises(gt.RunError, match="already holds results"):
        gt.run(small_scenario, perception="estimated", seed=SEED, out=tmp_path / "py")


def test_threads_and_indices_do_not_change_records(small_scenario):
    raw = gt.run(small_scenario, perception="oracle", seed=3, threads=2)
    full = strip_timings(raw)
    one = strip_timings(gt.run(small_scenario, perception="oracle", seed=3, threads=1))
    assert full == one
    part = strip_timings(gt.run(small_scenario, perception="oracle", seed=3, indices=[3, 1]))
    assert part == [full[3], full[1]]
    assert gt.summarize(raw)["objects"].keys() == {"box", "bottle"}


def test_write_records_and_tqdm_like_progress(small_scenario, tmp_path):
    class Bar:
        n = 0
        total = None

        def update(self, k):
            self.n += k

    bar = Bar()
    records = gt.run(PAPER, perception="oracle", seed=4, overrides=SMALL, progress=bar)
    assert bar.n == 4 and bar.total == 4
    summary = gt.write_records(tmp_path / "w", small_scenario, records[::-1], perception="oracle", seed=4)
    assert strip_timings(gt.load_records(tmp_path / "w")) == strip_timings(records)
    assert summary == json.loads((tmp_path / "w" / "summary.json").read_text())
    with pytest.raises(gt.RunError, match="trial 1 is of 'box'"):
        gt.write_records(tmp_path / "w2", small_scenario, records, trials=1, perception="oracle", seed=4)


def test_run_errors(small_scenario):
    with pytest.raises(ValueError, match="perception"):
        gt.run(small_scenario, perception="psychic")
    with pytest.raises(gt.SetupError, match="does not exist"):
        gt.run(small_scenario, perception="oracle", indices=[99])
    with pytest.raises(ZeroDivisionError):
        gt.run(small_scenario, perception="oracle", progress=lambda r: 1 / 0)


def test_candles_elementwise_pool_is_off_unless_the_user_sets_it():
    # As in the CLI: one thread for candle's pool, so the library's own threads are not
    # serialised on its lock; a user's own setting wins.
    code = "import os, grasp_testbed; print(os.environ['CANDLE_NUM_THREADS'])"
    env = {k: v for k, v in os.environ.items() if k != "CANDLE_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"
    env["CANDLE_NUM_THREADS"] = "2"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "2"
