"""Keyboard teleoperation, headless: key events posted to pygame (SDL dummy video driver)."""

import gymnasium as gym
import numpy as np
import pytest
from helpers import FAKE_ID

from psl_gym.cli import main
from psl_gym.data.datasets import DatasetWriter, dataset_exists, load_dataset
from psl_gym.data.teleop import TeleopSession, no_display_reason
from psl_gym.envs.commands import COMMANDS, KEY_COMMANDS

pygame = pytest.importorskip("pygame", reason="pygame is not installed")


_POSTED: list = []  # pygame 2.6 may reuse a posted Event's memory once nothing refers to it


def press(*keys):
    for key in keys:
        event = pygame.event.Event(pygame.KEYDOWN, key=key)
        _POSTED.append(event)
        pygame.event.post(event)


@pytest.fixture()
def session(datasets_path):
    env = gym.make(FAKE_ID, render_mode="rgb_array")
    made = TeleopSession(env, DatasetWriter("keys-v0", env), seed=3, fps=0)
    pygame.event.clear()
    yield made
    pygame.display.quit()


def test_keys_latch_commands_and_return_keeps_the_episode(session):
    press(pygame.K_UP)
    for _ in range(3):
        assert session.step()
    press(pygame.K_LEFT)
    session.step()
    session.step()
    press(pygame.K_RETURN, pygame.K_ESCAPE)
    assert not session.step()
    episode = load_dataset("keys-v0")[0]
    expected = [COMMANDS["forward"]] * 3 + [COMMANDS["turn left"]] * 2
    np.testing.assert_allclose(episode.actions, expected)
    assert episode.truncations.tolist() == [False] * 4 + [True]  # ended by the teacher
    assert session.window is not None and session.window.get_size() == (80, 60)


def test_backspace_discards_and_escape_quits_without_saving(session):
    press(pygame.K_DOWN)
    session.step()
    press(pygame.K_BACKSPACE)
    session.step()  # a new episode, stopped: the command resets, and nothing is recorded
    assert len(session.recorder) == 0 and session.command == "stop"
    press(pygame.K_ESCAPE)
    assert not session.step()
    assert session.writer.episodes == 0 and not dataset_exists("keys-v0")


def test_an_episode_that_ends_by_itself_is_kept_and_the_next_seed_starts(session):
    press(pygame.K_s)  # slow
    steps = 0
    while session.writer.episodes == 0:
        session.step()
        steps += 1
    assert steps == 80  # the stand-in env's time limit
    assert session.seed == 4 and len(session.recorder) == 0
    metadata = next(iter(load_dataset("keys-v0").storage.get_episode_metadata([0])))
    assert metadata["seed"] == 3


def test_nothing_is_recorded_before_the_first_command_key(session):
    """A person takes a moment before the first key (on the real robot, to put it at the
    start): those stages are no demonstration, and the env is not stepped."""
    steps = []
    real_step = session.env.step
    session.env.step = lambda action: steps.append(action) or real_step(action)
    press(pygame.K_SPACE)  # stop is no start
    for _ in range(5):
        assert session.step()
    assert len(session.recorder) == 0 and not steps
    press(pygame.K_UP)
    session.step()
    session.step()
    assert len(session.recorder) == 2 and len(steps) == 2
    press(pygame.K_RETURN, pygame.K_ESCAPE)
    session.step()
    episode = load_dataset("keys-v0")[0]
    np.testing.assert_allclose(episode.actions, [COMMANDS["forward"]] * 2)
    assert episode.observations.shape[0] == 3  # the start, read at the first key, and 2 steps


def test_every_command_has_a_key():
    assert set(KEY_COMMANDS.values()) == set(COMMANDS)
    assert all(-1 <= v <= 1 for pair in COMMANDS.values() for v in pair)


def test_the_teleop_command_records_until_the_episodes_are_kept(datasets_path, capsys, monkeypatch):
    from psl_gym.cli import teleop

    monkeypatch.setattr(teleop, "check_display", lambda pygame: None)  # the dummy driver: tests
    pygame.display.init()
    press(pygame.K_UP)  # driven until the stand-in env's time limit ends (and keeps) it
    status = main(["teleop", FAKE_ID, "--dataset", "cli-v0", "--episodes", "1", "--fps", "0"])
    assert status == 0 and "kept 1 episodes" in capsys.readouterr().out
    assert load_dataset("cli-v0").total_episodes == 1
    status = main(["teleop", FAKE_ID, "--dataset", "cli-v0", "--episodes", "1"])
    assert status == 2 and "already exists" in capsys.readouterr().err
    with pytest.raises(SystemExit) as refused:  # argparse refuses the count
        main(["teleop", FAKE_ID, "--dataset", "new-v0", "--episodes", "0"])
    assert refused.value.code == 2 and "--episodes: must be" in capsys.readouterr().err
    assert main(["teleop", FAKE_ID, "--dataset", "new-v0", "--fps", "-1"]) == 2
    assert "--fps must be" in capsys.readouterr().err
    assert not dataset_exists("new-v0")


def test_the_khepera_arena_is_shown_and_driven(datasets_path):
    import psl_gym  # noqa: F401  (registers the envs)

    env = gym.make("KheperaLoad-v0", render_mode="rgb_array")
    session = TeleopSession(env, DatasetWriter("khepera-v0", env), seed=0, fps=0)
    pygame.event.clear()
    press(pygame.K_UP)
    session.step()
    session.step()
    frame = env.render()
    assert session.window.get_size() == (frame.shape[1], frame.shape[0])
    assert session.recorder.infos[-1]["command"] == (20, 20)
    press(pygame.K_RETURN, pygame.K_ESCAPE)
    assert not session.step()
    assert load_dataset("khepera-v0").recover_environment().spec.id == "KheperaLoad-v0"
    pygame.display.quit()


def test_without_a_display_the_teleop_command_stops_at_once(datasets_path, capsys):
    """The tests' SDL dummy driver is what a user without a display gets: a window no one sees."""
    status = main(["teleop", FAKE_ID, "--dataset", "cli-v0", "--fps", "0"])
    err = capsys.readouterr().err
    assert status == 2 and "teleop needs a display for its window" in err and "dummy" in err
    assert not dataset_exists("cli-v0")


@pytest.mark.parametrize(
    "environ, platform, reason",
    [
        ({}, "linux", "neither DISPLAY nor WAYLAND_DISPLAY is set"),
        ({"DISPLAY": ""}, "linux", "neither DISPLAY nor WAYLAND_DISPLAY is set"),
        ({"DISPLAY": ":0"}, "linux", None),
        ({"WAYLAND_DISPLAY": "wayland-0"}, "linux", None),
        ({"SDL_VIDEODRIVER": "offscreen", "DISPLAY": ":0"}, "linux", "'offscreen'"),
        ({"SDL_VIDEODRIVER": "dummy"}, "darwin", "'dummy'"),
        ({"SDL_VIDEODRIVER": "kmsdrm"}, "linux", None),  # a console framebuffer: real
        ({"SDL_VIDEODRIVER": "wayland,dummy"}, "linux", None),  # SDL tries wayland first
        ({}, "darwin", None),
        ({}, "win32", None),
    ],
)
def test_a_missing_display_is_named(environ, platform, reason):
    found = no_display_reason(environ, platform)
    assert found == reason if reason is None else reason in found


def test_ctrl_c_in_teleop_says_what_the_dataset_kept(datasets_path, capsys, monkeypatch):
    from psl_gym.cli import teleop

    monkeypatch.setattr(teleop, "check_display", lambda pygame: None)  # the dummy driver: tests
    pygame.display.init()
    press(pygame.K_UP)  # driven until the stand-in env's time limit ends (and keeps) it
    assert main(["teleop", FAKE_ID, "--dataset", "cli-v0", "--episodes", "1", "--fps", "0"]) == 0
    capsys.readouterr()

    def interrupted(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(teleop.TeleopSession, "run", interrupted)
    argv = ["teleop", FAKE_ID, "--dataset", "cli-v0", "--overwrite", "--fps", "0"]
    assert main(argv) == 130
    assert "dataset 'cli-v0' is left as it was" in capsys.readouterr().err
    assert load_dataset("cli-v0").total_episodes == 1
