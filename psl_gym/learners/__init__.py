"""Sequence learners: PSL and the paper's baselines. Plain Python, no gymnasium.

All three share one protocol: ``learn(sequence) -> LearnTrace``, ``predict(history)``,
``predict_sequence(history, n)``, ``len()`` = model size, ``to_dict()``/``from_dict()``,
``save(path)``/``load(path)``. :func:`load_learner` reads whichever learner a file holds.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "library.json.gz"
>>> psl = PSL()
>>> _ = psl.learn([(10, -10), (0, 1, 2), (10, -10), (0, 1, 2)])
>>> psl.save(path)
>>> load_learner(path).predict([(10, -10)])
(0, 1, 2)
"""

from __future__ import annotations

import os

from psl_gym.learners import codec
from psl_gym.learners.markov import FirstOrderMarkov
from psl_gym.learners.psl import PSL, Hypothesis
from psl_gym.learners.slearning import SLearning
from psl_gym.learners.trace import LearnTrace, PassResult

LEARNERS = {"PSL": PSL, "SLearning": SLearning, "FirstOrderMarkov": FirstOrderMarkov}
Learner = PSL | SLearning | FirstOrderMarkov


def load_learner(path: str | os.PathLike) -> Learner:
    """The learner a learner file holds; ``FileFormatError`` naming the file and problem."""
    return codec.from_file(path, LEARNERS)


def learner_from_dict(payload: dict) -> Learner:
    """The learner of any ``to_dict()`` payload (``ValueError`` when it is malformed)."""
    name = payload.get("learner") if isinstance(payload, dict) else None
    cls = LEARNERS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError("payload has no known 'learner' (PSL, SLearning, FirstOrderMarkov)")
    return cls.from_dict(payload)


__all__ = [
    "PSL",
    "SLearning",
    "FirstOrderMarkov",
    "Hypothesis",
    "LearnTrace",
    "PassResult",
    "load_learner",
    "learner_from_dict",
]
