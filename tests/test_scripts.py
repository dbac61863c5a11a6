"""Every script under ``scripts/`` still imports and parses its arguments (``--help``): the
benchmark and development scripts run outside the test suite, so nothing else would notice
an import or an argument that rotted."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPTS = sorted((Path(__file__).resolve().parents[1] / "scripts").glob("*.py"))


def test_there_are_scripts():
    assert len(SCRIPTS) >= 10


@pytest.mark.parametrize("script", SCRIPTS, ids=[script.stem for script in SCRIPTS])
def test_a_script_shows_its_usage(script):
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    command = [sys.executable, str(script), "--help"]
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout


def test_psl_dev_names_the_agent_for_another_fallback():
    script = next(script for script in SCRIPTS if script.stem == "psl_dev")
    command = [sys.executable, str(script), "--option", 'fallback="repeat"']
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--agent psl-repeat" in result.stderr
