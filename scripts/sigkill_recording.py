"""Kill a recording with SIGKILL at random moments and check, after each kill, that the
dataset still opens with every episode it had counted (psl-gym's reader and Minari's).

    python3 scripts/sigkill_recording.py --kills 40 --seed 0

A child process appends one Task 2 teacher episode to the dataset again and again; the parent
kills it after a random 0.05-1.5 s, then reads the dataset. It stops at the first kill that
leaves a dataset no reader can open. The dataset grows by tens of episodes a kill, so later
kills hit appends to a larger file.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

DATASET = "stress/sigkill-v0"


def child() -> None:
    """Append the same episode until killed."""
    from psl_gym.agents.loading import make_env_and_policy
    from psl_gym.data.datasets import DatasetWriter
    from psl_gym.data.episodes import run_episode
    from psl_gym.experiments import protocol

    env, teacher = make_env_and_policy(protocol.CORRIDOR, "teacher", {})
    episode = run_episode(env, teacher, seed=0)
    with DatasetWriter(DATASET, env, append=True) as writer:
        writer.add(episode)  # a dataset to find after the first kill
        print("ready", flush=True)
        while True:
            writer.add(episode)


def check() -> int:
    """The dataset's episode count; raises if a reader cannot open it whole."""
    import minari

    from psl_gym.data.datasets import load_dataset, load_demonstrations

    count = load_dataset(DATASET).total_episodes
    assert len(load_demonstrations([DATASET]).episodes) == count
    dataset = minari.load_dataset(DATASET)
    assert dataset.total_steps == sum(len(episode) for episode in dataset)
    return count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child()
        return
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory() as folder:
        os.environ["MINARI_DATASETS_PATH"] = folder
        for kill in range(args.kills):
            process = subprocess.Popen(
                [sys.executable, __file__, "--child"], stdout=subprocess.PIPE, text=True
            )
            if process.stdout.readline().strip() != "ready":
                raise SystemExit(f"the child did not start (exit {process.wait()})")
            time.sleep(rng.uniform(0.05, 1.5))
            process.send_signal(signal.SIGKILL)
            process.wait()
            try:
                count = check()
            except Exception as exc:  # what a reader would meet
                print(json.dumps({"kill": kill, "broken": f"{type(exc).__name__}: {exc}"}))
                raise SystemExit(1) from None
            print(json.dumps({"kill": kill, "episodes": count}), flush=True)
    print(json.dumps({"kills": args.kills, "broken": 0}))


if __name__ == "__main__":
    main()
