"""Shared test helpers: the sample set, for every test that runs over it."""

from __future__ import annotations

from pathlib import Path

SAMPLES = Path(__file__).resolve().parent.parent / "samples"


def sample_files() -> list[Path]:
    """Every inclusion file in samples/ (CSV and JSON), sorted by name.

    Use it to parametrize: ``@pytest.mark.parametrize("path", sample_files(), ids=lambda p: p.name)``
    (import it with ``from conftest import sample_files``).
    """
    return sorted(p for p in SAMPLES.iterdir() if p.suffix in (".csv", ".json"))
