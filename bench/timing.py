"""Time the reachable-set bound of the coordination dynamics (fleetsync.verify.timing).

One JSON line per case: ``case``, ``n``, ``intervals``, ``cells`` (grid cells), ``window_s``,
``wall_s`` and ``cpu_s`` of :func:`fleetsync.verify.timing.reachable_timing`, ``max_gap_s``,
``gamma_dot_max`` and ``valid``. Cases ``n x K``: n vehicles on a terminal schedule of K random
undirected intervals of 0.5 s (final network all-to-all), a = 1.5, b = 3.6, initial gamma
offsets of 0.01 s, ||alpha|| <= 0.01 (g_alpha rho).

Usage: ``python bench/timing.py [--cases 4x5 8x5 8x50 16x5]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from fleetsync.coordination.graphs import laplacian
from fleetsync.verify.certificate import LaplacianSchedule
from fleetsync.verify.timing import reachable_timing

CASES = ("4x5", "8x5", "8x50", "16x5")


def one(case: str) -> dict[str, object]:
    """Time one case (module docstring)."""
    n, k = (int(x) for x in case.split("x"))
    rng = np.random.default_rng(0)
    adj = []
    for _ in range(k):
        x = np.triu((rng.random((n, n)) < 0.5).astype(float), 1)
        adj.append(x + x.T)
    adj[-1] = np.ones((n, n)) - np.eye(n)
    schedule = LaplacianSchedule(0.5 * np.arange(k + 1), laplacian(np.array(adj)), "terminal")
    gamma0 = rng.uniform(-0.01, 0.01, n)
    wall, cpu = time.perf_counter(), time.process_time()
    bound = reachable_timing(schedule, 1.5, 3.6, gamma0, np.ones(n), alpha_ball=0.01)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {
        "case": case,
        "n": n,
        "intervals": k,
        "cells": bound.cells,
        "window_s": bound.window_s,
        "wall_s": round(wall, 4),
        "cpu_s": round(cpu, 4),
        "max_gap_s": bound.max_gap_s,
        "gamma_dot_max": float(bound.gamma_dot_max.max()),
        "valid": bound.valid,
    }


def main() -> None:
    """Print one JSON line per case."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", nargs="+", default=list(CASES))
    for case in parser.parse_args().cases:
        print(json.dumps(one(case)), flush=True)


if __name__ == "__main__":
    main()
