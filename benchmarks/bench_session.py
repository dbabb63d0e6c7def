"""The whole simulated session (``protocols/demo.toml``, the ``make demo`` session): wall time
by step, one JSON line each, and the total. Real time dominates (the simulated robot moves at
the speed the programs ask for), so this measures the session's own overhead on top of it."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit

from humrep_lab.session.demo import run_session_demo


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        s = run_session_demo(d, echo=False)
    for step, sec in s["step_seconds"].items():
        summary = s.get("steps", {}).get(step.split("-")[-1], {}).get("summary", {})
        emit(f"session_step/{step}", 1, sec, status="done" if summary is not None else "?")
    ref = s.get("steps", {}).get("refine", {}).get("summary", {})
    best = next((it for it in ref.get("iterations", [])
                 if it["iteration"] == ref.get("best_iteration")), {})
    emit("session_total", len(s["step_seconds"]), s["seconds"], status=s["status"],
         best_duration_error_percent=best.get("duration_error_percent"),
         best_nmae_percent=best.get("nmae_percent"))


if __name__ == "__main__":
    main()
