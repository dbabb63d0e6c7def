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
    p = sub.add_parser("tui", help="the operator's screen: run a protocol step by step")
    p.add_argument("protocol", nargs="?", default="protocols/dry-run.toml",
                   metavar="PROTOCOL.toml", help="the protocol (default: protocols/dry-run.toml)")
    p.add_argument("--resume", default=None, metavar="SESSION_DIR",
                   help="resume this session at its first unfinished step")
    p.add_argument("--sessions", default="sessions", metavar="DIR",
                   help="where new session folders go (default: sessions)")
    p.add_argument("--operator", default="",
                   help="operator name, recorded in session.toml (default: none)")
    p.add_argument("--specimen", default="",
                   help="specimen id, recorded in session.toml (default: none)")
    lab = p.add_mutually_exclusive_group()
    lab.add_argument("--sim", action="store_true", help="against the simulated lab")
    lab.add_argument("--host", default=None, help="against the real controller at HOST")
    p.add_argument("--lab-settings", default=None, metavar="LAB.toml",
                   help="the real lab's tracker and trigger box settings (with --host)")
    p.set_defaults(func=_tui)
