"""``humrep run`` (a protocol, headless), ``humrep protocol check`` and ``humrep session status``.

Heavy modules are imported inside the commands (``humrep --help`` stays fast).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _print_event(ev) -> None:
    if ev.kind == "step_started":
        print(f"[{ev.step}] started (attempt {ev.data.get('attempt')})", file=sys.stderr)
    elif ev.kind == "step_finished":
        tail = f": {ev.message}" if ev.message else ""
        print(f"[{ev.step}] {ev.data.get('status')}{tail}", file=sys.stderr)
    elif ev.kind == "progress" and ev.data.get("total"):
        done, total = ev.data["done"], ev.data["total"]
        if done == total or int(done) % max(1, int(total) // 4) == 0:
            print(f"[{ev.step}] {ev.message} {done:g}/{total:g}", file=sys.stderr)
    elif ev.kind == "message":
        print(f"[{ev.step}] {ev.message}", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    from humrep_lab.session.engine import Engine, ProtocolConsent
    from humrep_lab.session.launch import open_session

    ses = open_session(protocol=args.protocol, resume=args.resume, sessions_root=args.sessions,
                       name=args.name, operator=args.operator, specimen=args.specimen,
                       sim=args.sim, host=args.host, lab_settings=args.lab_settings)
    store, instruments = ses.store, ses.instruments
    consent = ProtocolConsent(granted=ses.protocol.robot_consent == "granted" or args.confirm)
    engine = Engine(store, ses.steps, ses.handlers, consent=consent, instruments=instruments)
    if not args.json:
        engine.subscribe(_print_event)
        print(f"session {store.root}", file=sys.stderr)
    try:
        result = engine.run()
    except KeyboardInterrupt:
        engine.request_abort("interrupted (Ctrl-C)")
        raise
    finally:
        if instruments is not None:
            instruments.close()
    doc = {"session": str(store.root), "status": result.status, "reason": result.reason,
           "step": result.step, "steps": {s.name: st for s, st in engine.status()}}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"{result.status}{': ' + result.reason if result.reason else ''}")
        print(f"session folder: {store.root}")
    return 0 if result.status == "completed" else 1


def _check(args: argparse.Namespace) -> int:
    from humrep_lab.session.protocol import load_protocol

    protocol = load_protocol(args.protocol)
    steps = protocol.steps()
    missing = [t.path for t in protocol.trials
               if not t.path.startswith("bundled:") and not Path(t.path).is_file()]
    doc = {"protocol": protocol.name, "steps": [s.name for s in steps],
           "robot_motions": [s.name for s in steps if s.moves_robot],
           "robot_consent": protocol.robot_consent, "missing_trials": missing}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"{protocol.name}: {len(steps)} steps, {len(doc['robot_motions'])} move the robot "
              f"(consent: {protocol.robot_consent})")
        for s in steps:
            print(f"  {s.name}{'  [robot moves]' if s.moves_robot else ''}")
        for m in missing:
            print(f"  missing trial file: {m}")
    return 1 if missing else 0


def _status(args: argparse.Namespace) -> int:
    from humrep_lab.session.engine import Engine, ProtocolConsent
    from humrep_lab.session.protocol import load_protocol
    from humrep_lab.session.store import SessionStore

    store = SessionStore.open(args.session)
    steps = load_protocol(store.protocol_path()).steps()
    engine = Engine(store, steps, {s.kind: (lambda ctx: None) for s in steps},
                    consent=ProtocolConsent(False))
    status = engine.status()
    nxt = engine.next_step()
    if args.json:
        print(json.dumps({"session": str(store.root), "next": nxt.name if nxt else None,
                          "steps": {s.name: st for s, st in status}}))
    else:
        for s, st in status:
            print(f"  {st:12s} {s.name}")
        print(f"next: {nxt.name if nxt else 'nothing (complete)'}")
    return 0


def add_session_arguments(p: argparse.ArgumentParser) -> None:
    """The options that open a session (shared by ``run`` and ``tui``)."""
    p.add_argument("--resume", metavar="SESSION_DIR", default=None,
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


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``run``, ``protocol check`` and ``session status``."""
    p = sub.add_parser("run", help="run a protocol headless as a new session (or resume one)")
    p.add_argument("protocol", nargs="?", metavar="PROTOCOL.toml", help="the protocol file")
    add_session_arguments(p)
    p.add_argument("--name", default=None, help="session name (default: the protocol's)")
    p.add_argument("--confirm", action="store_true",
                   help="consent to every robot motion of this run (headless)")
    p.add_argument("--json", action="store_true", help="print one JSON line")
    p.set_defaults(func=_run)

    pc = sub.add_parser("protocol", help="protocol files")
    psub = pc.add_subparsers(dest="protocol_command", metavar="SUBCOMMAND", required=True)
    c = psub.add_parser("check", help="parse a protocol and list its steps (a dry run)")
    c.add_argument("protocol", metavar="PROTOCOL.toml", help="the protocol file")
    c.add_argument("--json", action="store_true", help="print one JSON line")
    c.set_defaults(func=_check)

    ps = sub.add_parser("session", help="session folders")
    ssub = ps.add_subparsers(dest="session_command", metavar="SUBCOMMAND", required=True)
    st = ssub.add_parser("status", help="each step's status and the next step")
    st.add_argument("session", metavar="SESSION_DIR", help="the session folder")
    st.add_argument("--json", action="store_true", help="print one JSON line")
    st.set_defaults(func=_status)
