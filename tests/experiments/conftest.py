"""Shared fixtures of the study, sweep and backend tests: a tiny field and a local Ray."""

from pathlib import Path

import pytest

#: A short seeded step field (about 10 s of simulated time per trial).
TINY = str(Path(__file__).parent / "data" / "tiny-field.toml")


@pytest.fixture(scope="session")
def ray_local():
    """One local Ray with two CPUs for the whole session (backends reuse it)."""
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                 configure_logging=False)  # fmt: skip
    yield ray
    ray.shutdown()
