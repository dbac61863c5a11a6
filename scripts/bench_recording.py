"""What adding an episode to a dataset costs now that each goes into a copy of the HDF5 file
(safe against SIGKILL), against Minari's own append in place in the same run, and against the
time it takes to play the episode.

    PYTHONPATH=. python3 scripts/bench_recording.py --episodes 100

One teacher episode of Task 2 (the longest of Tasks 1-3) is played, then added ``--episodes``
times to a new dataset by each writer. Reported: the mean seconds per add over the first 20
adds (a paper-scale dataset) and over the last 20, their ratio to Minari's in place, and the
add's share of playing the episode.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
import types

from psl_gym.agents.loading import make_env_and_policy
from psl_gym.data.datasets import DatasetWriter
from psl_gym.data.episodes import run_episode
from psl_gym.experiments import protocol


def add_seconds(env, episode, count: int, *, in_place: bool) -> list[float]:
    """Seconds of each of ``count`` adds of ``episode`` to a new dataset."""
    seconds = []
    with tempfile.TemporaryDirectory() as folder:
        os.environ["MINARI_DATASETS_PATH"] = folder
        with DatasetWriter("bench/recording-v0", env) as writer:
            for _ in range(count):
                started = time.perf_counter()
                writer.add(episode)
                seconds.append(time.perf_counter() - started)
                if in_place and len(seconds) == 1:  # Minari's own append from the second on
                    storage = writer.dataset.storage
                    storage.update_episodes = types.MethodType(
                        type(storage).update_episodes, storage
                    )
    return seconds


def mean(values: list[float]) -> float:
    return sum(values) / len(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    env, teacher = make_env_and_policy(protocol.CORRIDOR, "teacher", {})
    started = time.perf_counter()
    episode = run_episode(env, teacher, seed=0)
    play_s = time.perf_counter() - started
    row: dict[str, float | int] = {"stages": len(episode), "play_s": round(play_s, 3)}
    for name, in_place in (("in_place", True), ("atomic", False)):
        seconds = add_seconds(env, episode, args.episodes, in_place=in_place)
        row[f"{name}_first20_s"] = round(mean(seconds[1:21]), 4)
        row[f"{name}_last20_s"] = round(mean(seconds[-20:]), 4)
    for part in ("first20", "last20"):
        row[f"ratio_{part}"] = round(row[f"atomic_{part}_s"] / row[f"in_place_{part}_s"], 2)
        row[f"atomic_{part}_share_of_play"] = round(row[f"atomic_{part}_s"] / play_s, 3)
    env.close()
    print(json.dumps(row))


if __name__ == "__main__":
    main()
