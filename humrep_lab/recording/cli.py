"""``humrep record recover|info`` and ``humrep replay``: capture files on the command line.

Only argparse at module level; the recording modules (mcap, numpy, rerun) are imported by the
command that needs them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _recover(args: argparse.Namespace) -> int:
    from humrep_lab.recording.recover import recover

    r = recover(Path(args.file), Path(args.out) if args.out else None, overwrite=args.force)
    doc = {"out": str(r.out), "messages": r.messages, "attachments": r.attachments,
           "metadata": r.metadata, "source_complete": r.source_complete,
           "stop_reason": r.stop_reason, "bytes_read": r.bytes_read,
           "source_bytes": r.source_bytes, "seconds": round(r.seconds, 4)}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"recovered {r.messages} messages, {r.attachments} attachments, {r.metadata} "
              f"metadata records from {args.file} ({r.bytes_read} of {r.source_bytes} bytes; "
              f"{r.stop_reason or 'complete'}) into {r.out}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from humrep_lab.recording.reader import read_capture

    c = read_capture(Path(args.file))
    tr, jt = c.tracker, c.joints
    doc = {"file": args.file, "complete": c.complete,
           "tracker_frames": len(tr), "markers": int(tr.markers_m.shape[1]),
           "rigid_bodies": sorted(tr.T_OT_body), "joint_samples": len(jt),
           "sync_edges": len(c.sync), "events": [e.kind for e in c.events],
           "dropped": c.dropped, "attachments": sorted(c.attachments),
           "metadata": sorted(c.metadata)}
    print(json.dumps(doc) if args.json else "\n".join(f"{k}: {v}" for k, v in doc.items()))
    return 0


def _replay_session(args: argparse.Namespace) -> int:
    from humrep_lab.session.replay import replay_session

    out = Path(args.out) if args.out else Path(args.capture) / "replay"
    doc = replay_session(args.capture, out)
    if args.json:
        print(json.dumps(doc, allow_nan=False))
    else:
        for st in doc["steps"]:
            worst = max(st["compared"].values(), default=0.0)
            detail = (f"largest relative difference {worst:.1e}" if st["compared"]
                      else st["note"])
            print(f"  {st['status']:9s} {st['step']}: {detail}")
        verdict = ("every re-derived result equals the stored one" if not doc["different"]
                   else "DIFFERENT: " + ", ".join(doc["different"]))
        print(f"{args.capture}: {len(doc['rederived'])} steps re-derived from the raw files; "
              f"{verdict} (rtol {doc['rtol']:g}); wrote {out / 'replay.json'}")
    return 0 if not doc["different"] else 1


def _replay(args: argparse.Namespace) -> int:
    if (Path(args.capture) / "session.toml").is_file():
        return _replay_session(args)
    from humrep_lab.recording.replay import replay

    out = Path(args.out) if args.out else Path(args.capture).with_suffix("")
    rrd = None
    if args.rerun is not None:
        rrd = Path(args.rerun) if args.rerun else out / "capture.rrd"
    doc = replay(Path(args.capture), out, rrd=rrd)
    if args.json:
        print(json.dumps(doc, allow_nan=False))
    else:
        s = doc["sync"]
        print(f"{args.capture}: {doc['tracker_frames']} tracker frames, {doc['joint_samples']} "
              f"joint samples; clock offset by trigger vs FK cross-check: "
              f"{s['cross_check_lag_s'] * 1e3:.2f} ms (bound {s['bound_s'] * 1e3:.1f} ms)")
        print(f"  verification: {'all goals met' if doc['all_pass'] else 'a goal failed'}; "
              f"wrote {doc['out']}" + (f"; rerun: {doc['rrd']}" if doc.get("rrd") else ""))
    return 0 if doc["all_pass"] else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``record`` (recover, info) and ``replay`` to the top-level parser."""
    p = sub.add_parser("record", help="capture files (MCAP): recover a crashed one, summarize")
    rs = p.add_subparsers(dest="record_command", metavar="SUBCOMMAND")
    rs.required = True
    r = rs.add_parser("recover", help="turn a crashed NAME.mcap.part into a valid MCAP with "
                                      "everything that reached the disk")
    r.add_argument("file", metavar="FILE.part", help="the crashed capture (NAME.mcap.part)")
    r.add_argument("--out", default=None, help="output (default: NAME.mcap beside it)")
    r.add_argument("--force", action="store_true", help="overwrite an existing output")
    r.add_argument("--json", action="store_true", help="print one JSON line")
    r.set_defaults(func=_recover)
    i = rs.add_parser("info", help="what a capture holds (frames, samples, events, drops)")
    i.add_argument("file", metavar="CAPTURE.mcap", help="a capture file")
    i.add_argument("--json", action="store_true", help="print one JSON line")
    i.set_defaults(func=_info)

    p = sub.add_parser("replay", help="re-derive verification, kinetics and the report from a "
                                      "capture alone (optionally log it to rerun), or every "
                                      "step of a session folder from its raw files")
    p.add_argument("capture", metavar="CAPTURE.mcap|SESSION_DIR",
                   help="a capture file, or a session folder (every step)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default: the capture's name without .mcap; for a "
                        "session SESSION_DIR/replay)")
    p.add_argument("--rerun", nargs="?", const="", default=None, metavar="FILE.rrd",
                   help="also log the scene to an .rrd (default DIR/capture.rrd)")
    p.add_argument("--json", action="store_true", help="print one JSON line")
    p.set_defaults(func=_replay)
