"""``humrep report DIR --out OUT``: trial reports and the library report of verified trials.

``DIR`` is one verification folder (holding ``verification.json``) or a folder with
verification folders at any depth. Each trial's report goes to ``OUT/trials/<name>/`` (the
name is the folder's path below ``DIR`` with ``/`` replaced by ``__``), the library report
(boxplots, ``summary.csv``) to ``OUT/index.html``. ``OUT`` defaults to ``DIR/report``; report
folders found under ``DIR`` are skipped, so the command can be run again.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def trial_name(root: Path, directory: Path) -> str:
    """The report name of ``directory`` found under ``root``: its relative path joined by
    ``__`` (``root`` itself: its own name).

    >>> trial_name(Path("v"), Path("v/s01/JJ_01"))
    's01__JJ_01'
    """
    rel = directory.relative_to(root)
    return "__".join(rel.parts) if rel.parts else (root.resolve().name or "trial")


def run_report(root: str | Path, out: str | Path | None = None) -> tuple[Path, int]:
    """Write every trial report and the library report; return the library ``index.html``
    and the number of trials."""
    from humrep_lab.fileio import output_folder
    from humrep_lab.verify.report import find_verification_dirs, library_report, trial_report

    root = Path(root)
    out_dir = Path(out) if out is not None else root / "report"
    output_folder(out_dir)
    dirs = find_verification_dirs(root, exclude=[out_dir])
    names = [trial_name(root, d) for d in dirs]
    pages: dict[str, Path] = {}
    for d, name in zip(dirs, names, strict=True):
        pages[name] = trial_report(d, out_dir / "trials" / name, name=name)
    return library_report(dirs, out_dir, names=names, trial_pages=pages), len(dirs)


def _report(args: argparse.Namespace) -> int:
    index, n = run_report(args.dir, args.out)
    if args.json:
        print(json.dumps({"dir": str(args.dir), "out": str(index.parent), "index": str(index),
                          "trials": n}))
        return 0
    print(f"wrote report {index} ({n} trial report{'s' if n != 1 else ''} in "
          f"{index.parent / 'trials'})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``report`` command to the top-level parser."""
    p = sub.add_parser("report", help="HTML/PNG reports of verified trials (per trial and "
                                      "library boxplots)",
                       description=__doc__.splitlines()[0])
    p.add_argument("dir", metavar="DIR_OF_VERIFICATIONS",
                   help="a verification folder, or a folder with verification folders below")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="report folder (default: DIR_OF_VERIFICATIONS/report)")
    p.add_argument("--json", action="store_true", help="print one JSON line (what was written)")
    p.set_defaults(func=_report)
