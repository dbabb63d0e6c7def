"""``humrep tui``: the operator's screen on a new or resumed session."""

from __future__ import annotations

import argparse


def _tui(args: argparse.Namespace) -> int:
    from humrep_lab.session.engine import Engine
    from humrep_lab.session.launch import open_session
    from humrep_lab.tui.app import OperatorApp
    from humrep_lab.tui.model import OperatorConsent

    ses = open_session(protocol=None if args.resume else args.protocol, resume=args.resume,
                       sessions_root=args.sessions, operator=args.operator,
                       specimen=args.specimen, sim=args.sim, host=args.host,
                       lab_settings=args.lab_settings)
    consent = OperatorConsent()
    engine = Engine(ses.store, ses.steps, ses.handlers, consent=consent,
                    instruments=ses.instruments)
    status = None
    if ses.instruments is not None:
        from humrep_lab.session.lab_steps import instrument_status

        def status():
            return instrument_status(ses.instruments)
    try:
        OperatorApp(engine, consent, instrument_status=status).run()
    finally:
        if engine.state.value in ("running", "waiting_operator"):
            engine.request_abort("operator closed the TUI")
        if ses.instruments is not None:
            ses.instruments.close()
    print(f"session folder: {ses.store.root}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``tui``."""
    from humrep_lab.session.cli import add_session_arguments

    p = sub.add_parser("tui", help="the operator's screen: run a protocol step by step")
    p.add_argument("protocol", nargs="?", default="protocols/dry-run.toml",
                   metavar="PROTOCOL.toml", help="the protocol (default: protocols/dry-run.toml)")
    add_session_arguments(p)
    p.set_defaults(func=_tui)
