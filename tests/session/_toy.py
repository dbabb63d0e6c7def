"""A toy protocol and handlers for engine tests: each step writes a file and counts its runs.

Run as a script (``python -m tests.session._toy SESSION_DIR KILL_AT MODE``) it resumes or creates
the session and SIGKILLs itself at a step boundary (MODE ``after``: right after the step's
result is persisted) or inside a step (MODE ``inside``), so tests can prove the resume.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

from humrep_lab.session.engine import Engine, ProtocolConsent, StepOutcome
from humrep_lab.session.protocol import parse_protocol
from humrep_lab.session.store import SessionStore

TOML = {
    "protocol": {"name": "toy", "trial_steps": ["prepare", "map", "program", "report"],
                 "repetitions": 1},
    "trials": [{"path": "bundled:cmu_14_14", "name": "t"}],
}


def protocol(tmp: Path):
    return parse_protocol(TOML, tmp / "toy.toml")


class AbortRecorder:
    """A controller stand-in that records ABORT (the engine's abort path without a lab)."""

    def __init__(self) -> None:
        import threading

        self.aborted = threading.Event()

    def abort(self) -> None:
        self.aborted.set()

    def close(self) -> None:
        pass


def handlers(kill_inside: str | None = None):
    def make(kind: str):
        def handler(ctx):
            if kill_inside == ctx.spec.name:
                (ctx.dir / "partial.txt").write_text("half")
                os.kill(os.getpid(), signal.SIGKILL)
            (ctx.dir / f"{kind}.txt").write_text(ctx.spec.name)
            return StepOutcome({"file": f"{kind}.txt"}, {"kind": kind})
        return handler
    return {k: make(k) for k in ("prepare", "map", "program", "report")}


def main() -> None:
    root, kill_at, mode = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
    proto = protocol(root.parent)
    store = SessionStore.open(root) if (root / "session.toml").exists() else None
    if store is None:
        raise SystemExit("no session")
    engine = Engine(store, proto.steps(), handlers(kill_at if mode == "inside" else None),
                    consent=ProtocolConsent(True))
    if mode == "after":
        def on_event(ev):
            if ev.kind == "step_finished" and ev.step == kill_at:
                os.kill(os.getpid(), signal.SIGKILL)
        engine.subscribe(on_event)
    engine.run()


if __name__ == "__main__":
    main()
