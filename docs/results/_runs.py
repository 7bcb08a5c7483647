"""Shared scaffold of the measurement scripts here: seeds and workers from the command
line, one field run per job in a process pool."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from multiprocessing import Pool
from typing import Any


def arguments(doc: str, seeds: int = 30) -> argparse.ArgumentParser:
    """A parser with ``--seeds`` (tuning seeds 0..N-1) and ``--workers``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=seeds)
    ap.add_argument("--workers", type=int, default=2)
    return ap


def field_arguments(doc: str, seeds: int, family: str = "belly-random") -> argparse.ArgumentParser:
    """:func:`arguments` with ``--family`` and ``--belly-sensors`` (default off)."""
    ap = arguments(doc, seeds)
    ap.add_argument("--family", default=family)
    ap.add_argument("--belly-sensors", choices=("on", "off"), default="off")
    return ap


def field_jobs(a: argparse.Namespace) -> list[tuple[str, bool, int]]:
    """(family, belly sensors, seed) per tuning seed of :func:`field_arguments`' answer."""
    return [(a.family, a.belly_sensors == "on", s) for s in range(a.seeds)]


def seeded_field(family: str, seed: int, belly: bool) -> Any:
    """The field scenario ``family`` at ``seed``, with or without belly sensors."""
    from dataclasses import replace

    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.experiments.seeding import field_scenario

    sc = field_scenario(load_scenario(family), seed)
    return replace(sc, robot=replace(sc.robot, belly_sensors=belly))


def pooled(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int) -> list[Any]:
    """``fn`` over ``jobs`` in ``workers`` processes (a fresh one per job), in order."""
    with Pool(workers, maxtasksperchild=1) as pool:
        return pool.map(fn, jobs, chunksize=1)


class Recorder:
    """Base of the scripts' observers: ``rows`` keyed by period; start and close do nothing."""

    def __init__(self) -> None:
        self.rows: dict[int, tuple[float, ...]] = {}

    def start(self, robot: object, controller: object, reading: object) -> None: ...

    def close(self, error: str | None) -> None: ...
