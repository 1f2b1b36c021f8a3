"""The type stubs (`_native.pyi`) describe the extension as it is: mypy's stubtest compares
every name, signature and default with the compiled module."""

import subprocess
import sys

import pytest


def test_the_stubs_match_the_extension():
    pytest.importorskip("mypy.stubtest", reason="mypy is a test tool (cargo xtask test installs it)")
    result = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "grasp_testbed._native"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert "Success" in result.stdout
