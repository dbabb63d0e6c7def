"""Open a session for the CLI and the TUI: a new one from a protocol, or an existing one to
resume; the handlers its steps need and the instruments (simulated lab or real) when it uses
any."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from humrep_lab.errors import InputFormatError
from humrep_lab.session.engine import Instruments, StepHandler
from humrep_lab.session.protocol import Protocol, StepSpec
from humrep_lab.session.store import SessionStore

#: Step kinds that need instruments (the others run offline).
LAB_KINDS = frozenset({"connect", "upload", "run", "pivot_probe", "calibrate_frames",
                       "digitize_humerus", "refine"})


@dataclass
class OpenSession:
    store: SessionStore
    protocol: Protocol
    steps: list[StepSpec]
    handlers: dict[str, StepHandler]
    instruments: Instruments | None


def open_session(*, protocol: str | Path | None = None, resume: str | Path | None = None,
                 sessions_root: str | Path = "sessions", name: str | None = None,
                 operator: str = "", specimen: str = "", sim: bool = False,
                 host: str | None = None, lab_settings: str | None = None) -> OpenSession:
    """A new session from ``protocol`` or the session folder ``resume``."""
    from humrep_lab.session.offline_steps import HANDLERS
    from humrep_lab.session.protocol import load_protocol

    if (protocol is None) == (resume is None):
        raise InputFormatError("give a protocol or --resume SESSION_DIR (one of them)",
                               field="PROTOCOL")
    if resume is not None:
        store = SessionStore.open(resume)
        proto = load_protocol(store.protocol_path())
    else:
        proto = load_protocol(protocol)
        store = None
    steps = proto.steps()
    needs_lab = any(s.kind in LAB_KINDS for s in steps)
    if needs_lab and not (sim or host):
        raise InputFormatError("this protocol uses instruments", field="--sim/--host",
                               expected="--sim (the simulated lab) or --host H")
    handlers = dict(HANDLERS)
    instruments = None
    if needs_lab:   # opened before a new folder is made: a lab that cannot open leaves none
        from humrep_lab.session.lab_steps import HANDLERS as LAB
        from humrep_lab.session.lab_steps import open_instruments

        handlers.update(LAB)
        instruments = open_instruments(sim=sim, host=host, lab_settings=lab_settings)
    if store is None:
        try:
            store = SessionStore.create(sessions_root, name or proto.name, proto,
                                        operator=operator, specimen=specimen,
                                        lab="sim" if sim else (host or "offline"))
        except BaseException:
            if instruments is not None:
                instruments.close()
            raise
    return OpenSession(store, proto, steps, handlers, instruments)
