"""Drive the robot from the keyboard (a pygame window) and record each episode as a demonstration.

``psl-gym teleop KheperaLoad-v0 --dataset my-load-v0`` opens a window showing the arena. A key
latches a command, as a teacher at the robot's keyboard would (the scripted teachers use the
same commands):

    up / w  forward      s  slow        left / right  turn      a / d  spin left / right
    down    back         space  stop

An episode starts at the first command key other than stop: until then nothing is recorded, so
you can take your time (and, on the real robot, put it at the start: the window shows its
readings as you move it, and its first observation is read at that key). Return ends the
episode and keeps it; backspace throws the running episode away and starts again; escape (or
closing the window) quits, dropping the unfinished episode. An episode that ends by itself
(task done, time limit) is saved and the next one starts with the next seed. Every kept episode
goes to the Minari dataset at once, so quitting loses nothing kept.

Without a display SDL opens a window no one sees and the session waits for keys forever, so the
command first asks :func:`no_display_reason`; :class:`TeleopSession` itself runs on SDL's dummy
driver too (that is how the tests press keys).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from psl_gym.envs.commands import COMMANDS, DISCARD_KEY, KEEP_KEY, KEY_COMMANDS, QUIT_KEY
from psl_gym.envs.khepera import STAGE_DURATION_S

HEADLESS_VIDEO_DRIVERS = ("dummy", "offscreen")  # SDL drivers that draw into memory only


def no_display_reason(
    environ: Mapping[str, str] | None = None, platform: str | None = None
) -> str | None:
    """Why a window would not be seen (``SDL_VIDEODRIVER`` names a headless driver, or on Linux
    no ``DISPLAY``/``WAYLAND_DISPLAY`` for SDL to find), else ``None``.

    >>> no_display_reason({"SDL_VIDEODRIVER": "dummy"})
    "SDL_VIDEODRIVER is 'dummy', which draws no window"
    >>> no_display_reason({"DISPLAY": ":0"}, "linux") is None
    True
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    drivers = [d.strip().lower() for d in environ.get("SDL_VIDEODRIVER", "").split(",")]
    drivers = [d for d in drivers if d]
    if drivers and all(d in HEADLESS_VIDEO_DRIVERS for d in drivers):
        return f"SDL_VIDEODRIVER is {environ['SDL_VIDEODRIVER']!r}, which draws no window"
    has_display = environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")
    if not drivers and platform.startswith("linux") and not has_display:
        return "neither DISPLAY nor WAYLAND_DISPLAY is set"
    return None


class TeleopSession:
    """One keyboard session: call :meth:`step` once per stage (``run`` does, in real time).

    Tests post pygame key events (SDL's dummy video driver) and call ``step`` themselves.
    """

    def __init__(
        self,
        env: Any,
        writer: Any,
        *,
        seed: int = 0,
        fps: float = 1.0 / STAGE_DURATION_S,
        max_episodes: int | None = None,
    ) -> None:
        import pygame

        pygame.display.init()
        self.pygame = pygame
        self.env = env
        self.writer = writer
        self.seed = seed
        self.fps = fps
        self.max_episodes = max_episodes
        self.running = True
        self.window: Any = None
        self.clock = pygame.time.Clock()
        self._start_episode()

    def _start_episode(self) -> None:
        """Reset, to show where the episode starts; recording waits for the first key."""
        self.command = "stop"
        self.started = False
        self._reset()
        self._draw()

    def _reset(self) -> None:
        from psl_gym.data.episodes import EpisodeRecorder

        self.recorder = EpisodeRecorder(seed=self.seed)
        observation, info = self.env.reset(seed=self.seed)
        self.recorder.start(observation, info)

    def _end_episode(self, keep: bool) -> None:
        if keep and len(self.recorder) > 0:
            if not (self.recorder.terminations[-1] or self.recorder.truncations[-1]):
                self.recorder.truncations[-1] = True  # ended by the teacher
            self.writer.add(self.recorder)
            self.seed += 1
        if self.max_episodes is not None and self.writer.episodes >= self.max_episodes:
            self.running = False
        if self.running:
            self._start_episode()

    def handle(self, event: Any) -> None:
        """React to one pygame event."""
        pygame = self.pygame
        if event.type == pygame.QUIT:
            self.running = False
        elif event.type == pygame.KEYDOWN:
            name = pygame.key.name(event.key)
            if name in KEY_COMMANDS:
                self.command = KEY_COMMANDS[name]
            elif name == KEEP_KEY:
                self._end_episode(keep=True)
            elif name == DISCARD_KEY:
                self._end_episode(keep=False)
            elif name == QUIT_KEY:
                self.running = False

    def step(self) -> bool:
        """Handle pending events, then send the latched command for one stage.

        Returns whether the session goes on.
        """
        for event in self.pygame.event.get():
            self.handle(event)
            if not self.running:
                return False
        if not self.started:
            if self.command == "stop":  # no key yet: nothing to record
                self._reset()  # the robot read where it stands now, as the person moves it
                self._draw()
                self.clock.tick(self.fps or 1.0 / STAGE_DURATION_S)  # not a core spinning
                return self.running
            # The first key: the start is read now. The same seed gives a simulated env the
            # start it showed; the real robot is read where the person has put it.
            self._reset()
            self.started = True
        action = np.asarray(COMMANDS[self.command], dtype=np.float32)
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.recorder.add_step(action, observation, reward, terminated, truncated, info)
        self._draw()
        if terminated or truncated:
            self._end_episode(keep=True)
        if self.fps:
            self.clock.tick(self.fps)
        return self.running

    def run(self) -> int:
        """Run until the teacher quits (or ``max_episodes`` are kept); returns episodes kept."""
        try:
            while self.step():
                pass
        finally:
            self.pygame.display.quit()
        return self.writer.episodes

    def _draw(self) -> None:
        frame = self.env.render() if self.env.render_mode == "rgb_array" else None
        if frame is None:
            return
        pygame = self.pygame
        surface = pygame.surfarray.make_surface(np.swapaxes(np.asarray(frame), 0, 1))
        if self.window is None:
            self.window = pygame.display.set_mode(surface.get_size())
        self.window.blit(surface, (0, 0))
        command = self.command if self.started else "press a command key to start"
        pygame.display.set_caption(
            f"psl-gym teleop: {command} | kept {self.writer.episodes} | "
            "return keep, backspace discard, escape quit"
        )
        pygame.display.flip()
