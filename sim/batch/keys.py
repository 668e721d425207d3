"""Identity of a run: the hash of its resolved scenario and the package version."""

from __future__ import annotations

import hashlib
import json
from importlib import metadata
from typing import Any

#: Distribution name of the package.
DISTRIBUTION = "angprof"


def package_version() -> str:
    """The installed angprof version (``"unknown"`` when the package is not installed)."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown"


def canonical_json(data: Any) -> str:
    """JSON with sorted keys and no spaces: equal data give equal text."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def scenario_hash(scenario: Any) -> str:
    """SHA-256 (hex) of a scenario's resolved values (``Scenario.to_dict()``), defaults included.

    Where the scenario was loaded from does not count; two files that resolve to the same values
    have the same hash.
    """
    return hashlib.sha256(canonical_json(scenario.to_dict()).encode()).hexdigest()


def run_key(scenario: Any, version: str | None = None) -> str:
    """The resume key of a run: 20 hex digits of the hash of (resolved scenario, version)."""
    text = canonical_json({"scenario": scenario_hash(scenario),
                           "version": package_version() if version is None else version})
    return hashlib.sha256(text.encode()).hexdigest()[:20]
