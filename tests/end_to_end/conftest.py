"""The demo's output, made once per session and shared by the tests that read it.

``bayesaero demo`` with a short posterior (2 x 20 draws after 20) takes most of the
end-to-end suite's time; the demo test and the report tests read the same folder instead
of running it twice.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from pathlib import Path

import pytest

from bayesaero.cli import main


@dataclass(frozen=True)
class DemoRun:
    out: Path
    status: int
    lines: list[str]


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory) -> DemoRun:
    """``bayesaero demo --draws 20 --tune 20`` into a session folder: its folder, exit status and printed lines."""
    out = tmp_path_factory.mktemp("demo-run") / "demo"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = main(["demo", "--out", str(out), "--draws", "20", "--tune", "20"])
    return DemoRun(out, status, buf.getvalue().splitlines())

