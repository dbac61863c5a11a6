"""Sequence learners: PSL and the paper's baselines. Plain Python, no gymnasium."""
