"""Profiles -> jobs (method x scenario x seed), executed locally or on Ray."""

from __future__ import annotations

from pathlib import Path

PROFILE_DIR = Path(__file__).parent / "profiles"


def available_profiles() -> list[str]:
    """Names of the shipped run profiles."""
    return sorted(p.stem for p in PROFILE_DIR.glob("*.yaml"))
