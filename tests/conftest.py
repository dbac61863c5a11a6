"""Shared test settings: headless rendering, deterministic hypothesis runs."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, deadline=None, max_examples=60)
settings.load_profile("ci")

import pytest  # noqa: E402
from helpers import register_fake_env  # noqa: E402


@pytest.fixture()
def datasets_path(tmp_path, monkeypatch):
    """A private Minari datasets folder, with the stand-in env of tests/helpers.py registered."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    register_fake_env()
    return tmp_path / "datasets"
