"""Shared test settings: headless rendering, deterministic hypothesis runs, Ctrl-C as in a
terminal."""

import os
import signal

# Some tests press Ctrl-C, as a person at a terminal does. A suite started as a background job
# (``cmd &`` in a script) inherits an ignored SIGINT, and so would its child processes: give
# the process Python's own Ctrl-C handler, which the children get back as the default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, deadline=None, max_examples=60)
settings.load_profile("ci")

import pytest  # noqa: E402
from helpers import register_fake_env  # noqa: E402


def pytest_addoption(parser):
    parser.addoption(
        "--fuzz-long", action="store_true", help="run the fuzz suites with many more cases"
    )


def pytest_configure(config):
    # before the test modules are imported, so tests/fuzzing.py sees it
    if config.getoption("--fuzz-long"):
        os.environ["PSL_GYM_FUZZ_LONG"] = "1"


@pytest.fixture()
def datasets_path(tmp_path, monkeypatch):
    """A private Minari datasets folder, with the stand-in env of tests/helpers.py registered."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    register_fake_env()
    return tmp_path / "datasets"
