"""What the three learners share: multi-step prediction and learner files."""

from __future__ import annotations

import os
from collections.abc import Hashable, Sequence
from typing import Any, Self

from psl_gym.learners import codec


class SequenceLearner:
    """Base of PSL, S-Learning and 1MM: each defines ``predict``, ``to_dict``, ``from_dict``."""

    def predict(self, history: Sequence[Hashable]) -> Hashable | None:
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    @classmethod
    def from_dict(cls, payload: dict[str, Any]) -> Self:
        raise NotImplementedError

    @classmethod
    def _check_payload(cls, payload: Any) -> None:
        """``ValueError`` unless ``payload`` is a ``to_dict()`` object of this learner."""
        codec.require(payload, dict, "payload must be a JSON object")
        if payload.get("learner") != cls.__name__:
            raise ValueError(
                f"payload holds learner {payload.get('learner')!r}, not {cls.__name__!r}"
            )

    def predict_sequence(self, history: Sequence[Hashable], n: int) -> list[Hashable]:
        """``n`` events ahead (Sect. 3.2): append each prediction and predict again.

        Stops early when nothing matches."""
        extended = list(history)
        predicted: list[Hashable] = []
        for _ in range(n):
            event = self.predict(extended)
            if event is None:
                break
            predicted.append(event)
            extended.append(event)
        return predicted

    def save(self, path: str | os.PathLike) -> None:
        """Write a learner file (see :mod:`psl_gym.learners.codec`), atomically."""
        codec.save_payload(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Self:
        """Read a learner file of this class; ``FileFormatError`` naming the file and problem."""
        return codec.from_file(path, {cls.__name__: cls})
