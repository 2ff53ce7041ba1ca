"""The core computes today what it computed at commit fd64105, float for float.

See :mod:`goldens` (same folder) for what is stored and how to regenerate it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import goldens  # noqa: E402

STORED = json.loads(goldens.GOLDEN_FILE.read_text(encoding="utf-8"))
CASES = {label: (scenario, kwargs) for label, scenario, kwargs in goldens.cases()}


def test_every_golden_has_a_case_and_every_case_a_golden():
    assert sorted(CASES) == sorted(STORED)


@pytest.mark.parametrize("label", sorted(STORED))
def test_run_equals_its_golden(label):
    scenario, kwargs = CASES[label]
    got = goldens.record(scenario, **kwargs)
    want = STORED[label]
    # the summary first: its differences are the readable ones
    assert got["summary"] == want["summary"]
    assert got == want
