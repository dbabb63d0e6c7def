"""FANUC TP ASCII (.LS) programs: writer, parser and validator.

Units are FANUC's (see :mod:`instruments.fanuc.tp`): joints in deg in the controller convention
(J3 = θ3 − θ2), Cartesian X/Y/Z in mm and W/P/R in deg, segment times in s or ms.

What we write (:func:`write_ls`): ``/PROG``, a full ``/ATTR`` header (dates from ``created``,
``LINE_COUNT`` = number of /MN lines, ``PROG_SIZE`` and ``MEMORY_SIZE`` 0 because the controller
recomputes them on load), the optional ``/APPL`` block verbatim, numbered ``/MN`` lines
(``   3:J P[1] 0.024sec CNT100 ;``, ``   1:  UFRAME_NUM=0 ;``), ``/POS`` with joint values to
6 decimals (1e-6 deg, the ``%f`` the reference pipeline loaded on the lab's controller) and
``/END``, every line ending in CRLF. The same program and ``created`` give the same bytes.

What we read (:func:`parse_ls`): our own files and hand-written ones (numbered or not, LF or
CRLF, tabs, comments, registers, labels, WAIT/CALL, C moves over two lines, ``*`` values).
Every malformed input raises :class:`~humrep_lab.errors.InputFormatError` naming the file,
the line and the field.

What we check (:func:`validate`): see its docstring; :func:`save_ls` refuses to write a
program with validation errors unless ``validate=False`` is passed.

>>> from instruments.fanuc.tp import JointPosition, Motion, TPProgram
>>> p = TPProgram("DEMO", (Motion("J", 1, 20, "%"),),
...               {1: JointPosition(1, (0.0, 0.0, 0.0, 0.0, -90.0, 0.0))})
>>> [ln for ln in write_ls(p).split("\\r\\n") if ln.startswith("   1:")]
['   1:J P[1] 20% FINE ;']
>>> parse_ls(write_ls(p)) == p
True
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from humrep_lab.errors import HumrepError, InputFormatError
from humrep_lab.fileio import atomic_write
from humrep_lab.geometry import inv
from humrep_lab.robot import OUT_OF_LIMITS, UNREACHABLE, JointLimits, ik, m20ia
from instruments.fanuc.tp import (
    CartesianPosition,
    Instruction,
    JointPosition,
    Motion,
    Position,
    SpeedUnit,
    TPProgram,
)
from instruments.fanuc.units import from_xyzwpr

__all__ = [
    "MAX_NAME_LENGTH",
    "SUBTYPE_KEY",
    "UNITS",
    "Problem",
    "ProgramValidationError",
    "ValidationReport",
    "check_program_name",
    "format_speed",
    "load_ls",
    "parse_ls",
    "program_name",
    "save_ls",
    "validate",
    "write_ls",
]

# --- names ------------------------------------------------------------------------------------

MAX_NAME_LENGTH = 36
"""Longest program name accepted (characters). 36 is the R-30iA/R-30iB(+) pendant limit as we
know it from FANUC's operator manuals; no public source confirms it (fanuc.md §1.2, §5), so it is
a parameter: older RJ3 controllers want 8 or fewer. The reference's 19-character names
(``JJ_free_015_01_22_N``) loaded on the lab's controller, so anything up to 19 is proven."""

_NAME_CHARS = re.compile(r"[A-Z0-9_]*\Z")


def check_program_name(name: str, *, max_length: int = MAX_NAME_LENGTH) -> str:
    """Return ``name`` if the controller accepts it as a program name, else raise.

    Rules: 1..``max_length`` characters, upper-case letters A-Z, digits and ``_`` only, first
    character a letter. Lower case is refused rather than silently changed, because the name on
    the controller (upper case) is how the program is started and found again.

    >>> check_program_name("JJ_FREE_015_01_22_N")
    'JJ_FREE_015_01_22_N'
    """
    fix = f" (program_name() makes {program_name(name, max_length=max_length)!r})"
    expected = (f"1..{max_length} characters A-Z, 0-9 or _, starting with a letter")
    if not isinstance(name, str) or not name:
        raise InputFormatError("the program name is empty", field="name", expected=expected)
    if len(name) > max_length:
        raise InputFormatError(f"{name!r} has {len(name)} characters, more than {max_length}"
                               + fix, field="name", expected=expected)
    if not ("A" <= name[0].upper() <= "Z"):
        raise InputFormatError(f"{name!r} starts with {name[0]!r}, not a letter" + fix,
                               field="name", expected=expected)
    if name != name.upper() and _NAME_CHARS.match(name.upper()):
        raise InputFormatError(f"{name!r} has lower-case letters; the controller stores names "
                               f"in upper case (use {name.upper()!r})", field="name",
                               expected=expected)
    bad = next((c for c in name if not _NAME_CHARS.match(c)), None)
    if bad is not None:
        raise InputFormatError(f"{name!r} contains {bad!r}" + fix, field="name",
                               expected=expected)
    return name


def program_name(*parts: str | int, max_length: int = MAX_NAME_LENGTH) -> str:
    """A valid program name from arbitrary parts, joined by ``_`` (e.g. activity, subject, trial).

    Upper case; every run of other characters becomes one ``_``; a leading digit gets a ``P``
    in front (as RoboDK does). A name longer than ``max_length`` is cut and ends in ``_`` plus 4
    hex digits of a hash of the full text, so different long inputs stay different.

    >>> program_name("JJ_free", "015", "01", 22, "N")
    'JJ_FREE_015_01_22_N'
    >>> program_name("15 deg/s ramp")
    'P15_DEG_S_RAMP'
    """
    text = "_".join(str(p) for p in parts)
    name = re.sub(r"[^A-Z0-9]+", "_", text.upper()).strip("_") or "P"
    if not ("A" <= name[0] <= "Z"):
        name = "P" + name
    if len(name) > max_length:
        digest = hashlib.sha1(text.encode("utf-8", "surrogatepass")).hexdigest()[:4].upper()
        if max_length >= 6:
            name = name[:max_length - 5].rstrip("_") + "_" + digest
        else:
            name = name[:max_length]
    return name


# --- number and speed formats -----------------------------------------------------------------

UNITS: tuple[SpeedUnit, ...] = ("%", "mm/sec", "cm/min", "inch/min", "deg/sec", "sec", "msec")
_J_UNITS = frozenset({"%", "sec", "msec"})
_LC_UNITS = frozenset({"mm/sec", "cm/min", "inch/min", "deg/sec", "sec", "msec"})
_UNIT_LIST = "%, sec, msec, mm/sec, deg/sec, cm/min or inch/min"
_COORD_DECIMALS = 6


def _plain(v: float) -> str:
    """Shortest decimal text that reads back as ``v`` (no exponent); integers without a point."""
    return np.format_float_positional(float(v), unique=True, trim="-")


def format_speed(speed: float, unit: str) -> str:
    """Speed text of a motion line: ``20%``, ``0.024sec`` (at least 3 decimals: ms), ``24msec``.

    Values are written exactly (shortest decimal that reads back as the same float), so
    write→parse is lossless; whether the controller accepts the value is :func:`validate`'s job.

    >>> format_speed(0.024, "sec"), format_speed(1, "sec"), format_speed(24.0, "msec")
    ('0.024sec', '1.000sec', '24msec')
    """
    text = _plain(speed)
    if unit == "sec":
        whole, _, frac = text.partition(".")
        text = f"{whole}.{frac:0<3}"
    return text + unit


def _fmt_coord(v: float) -> str:
    if math.isnan(v):
        return f"{'*':>12}"
    text = f"{v:12.{_COORD_DECIMALS}f}"
    return text.replace("-0.000000", " 0.000000") if float(text) == 0.0 else text


# --- writer -----------------------------------------------------------------------------------

_ATTR_DEFAULTS = {"OWNER": "MNEDITOR", "FILE_NAME": "", "VERSION": "0", "PROTECT": "READ_WRITE",
                  "CONTROL_CODE": "00000000 00000000"}
_TCD_DEFAULTS = {"STACK_SIZE": "0", "TASK_PRIORITY": "50", "TIME_SLICE": "0",
                 "BUSY_LAMP_OFF": "0", "ABORT_REQUEST": "0", "PAUSE_REQUEST": "0"}
_ALL_DEFAULTS = {**_ATTR_DEFAULTS, **_TCD_DEFAULTS}
_COMPUTED = frozenset({"PROG_SIZE", "CREATE", "MODIFIED", "LINE_COUNT", "MEMORY_SIZE"})
_OWN_FIELDS = frozenset({"COMMENT", "DEFAULT_GROUP"})
SUBTYPE_KEY = "PROG_SUBTYPE"
"""``attributes`` key of the /PROG subtype (``Macro``, ``Cond``, ...); not an /ATTR field."""

_MOTION_START = re.compile(r"[JLCAS]\s")
_GLUED_MOTION = re.compile(r"[JLCAS](?:P|PR)\[")   # a motion type run into its target
_CRLF = "\r\n"


def _bad(problem: str, field: str, line: int | None = None,
         expected: str | None = None) -> InputFormatError:
    return InputFormatError(problem, line=line, field=field, expected=expected)


def _attr_line(key: str, value: str) -> str:
    width = 12 if len(key) < 12 else max(16, len(key) + 1)
    return f"{key:<{width}}= {value};"


def _check_text(text: str, field: str, line: int | None, forbidden: str = "") -> None:
    for c in "\r\n" + forbidden:
        if c in text:
            raise _bad(f"{text!r} contains {c!r}, which would break the .LS syntax", field, line)


def _pos_ref(index: int, positions: Mapping[int, Position]) -> str:
    pos = positions.get(index)
    comment = pos.comment if pos is not None else ""
    return f"P[{index}:{comment}]" if comment else f"P[{index}]"


def _motion_text(m: Motion, n: int, positions: Mapping[int, Position]) -> list[str]:
    """The /MN line(s) of a motion (two for ``C``) without the line-number prefix."""
    if m.kind not in ("J", "L", "C"):
        raise _bad(f"motion kind {m.kind!r}", "kind", n, "J, L or C")
    if m.unit not in UNITS:
        raise _bad(f"unit {m.unit!r}", "speed", n, _UNIT_LIST)
    if not math.isfinite(m.speed):
        raise _bad(f"speed {m.speed!r} is not a finite number", "speed", n)
    if m.cnt is not None and (not float(m.cnt).is_integer()):
        raise _bad(f"CNT {m.cnt!r} is not an integer", "termination", n)
    if m.acc is not None and (not float(m.acc).is_integer()):
        raise _bad(f"ACC {m.acc!r} is not an integer", "ACC", n)
    for opt in m.options:
        _check_text(opt, "options", n, ";")
        if not opt or opt != opt.strip():
            raise _bad(f"option {opt!r} is empty or has surrounding spaces", "options", n)
    term = "FINE" if m.cnt is None else f"CNT{int(m.cnt)}"
    tail = f"{format_speed(m.speed, m.unit)} {term}"
    if m.acc is not None:
        tail += f" ACC{int(m.acc)}"
    if m.options:
        tail += " " + " ".join(m.options)
    target = _pos_ref(m.position, positions)
    if m.kind == "C":
        if m.via is None:
            raise _bad("circular motion without a via point", "via", n)
        return [f"C {_pos_ref(m.via, positions)}", f"{target} {tail}"]
    if m.via is not None:
        raise _bad(f"{m.kind} motion with a via point P[{m.via}]", "via", n, "via only for C")
    return [f"{m.kind} {target} {tail}"]


def _position_lines(pos: Position) -> list[str]:
    head = f'P[{pos.index}:"{pos.comment}"]{{' if pos.comment else f"P[{pos.index}]{{"
    uf = "F" if pos.uframe is None else int(pos.uframe)
    ut = "F" if pos.utool is None else int(pos.utool)
    frames = f"   UF : {uf}, UT : {ut},"
    if isinstance(pos, JointPosition):
        v = pos.joints_deg
        body = [frames,
                "   " + ",   ".join(f"J{i + 1}={_fmt_coord(v[i])} deg" for i in range(3)) + ",",
                "   " + ",   ".join(f"J{i + 1}={_fmt_coord(v[i])} deg" for i in range(3, 6))]
    else:
        v = pos.xyzwpr
        body = [f"{frames}     CONFIG : '{pos.config}',",
                "   " + ",   ".join(f"{k} ={_fmt_coord(v[i])} mm"
                                    for i, k in enumerate("XYZ")) + ",",
                "   " + ",   ".join(f"{k} ={_fmt_coord(v[i + 3])} deg"
                                    for i, k in enumerate("WPR"))]
    if pos.extended:
        body[-1] += ","
        body.append("   " + ",   ".join(f"E{i + 1}={_fmt_coord(x)} {unit}"
                                        for i, (x, unit) in enumerate(pos.extended)))
    others = [ln for g, lines in pos.groups for ln in (f"   GP{g}:", *(f"\t{t}" for t in lines))]
    return [head, "   GP1:", *body, *others, "};"]


def _check_position(key: int, pos: Position) -> None:
    where = f"P[{key}]"
    if not isinstance(pos, (JointPosition, CartesianPosition)):
        raise _bad(f"{type(pos).__name__} is not a position", where)
    if isinstance(pos.index, bool) or not isinstance(pos.index, (int, np.integer)):
        raise _bad(f"index {pos.index!r} is not an integer", where)
    values = pos.joints_deg if isinstance(pos, JointPosition) else pos.xyzwpr
    if len(values) != 6:
        raise _bad(f"{len(values)} values", where, expected="6")
    if any(math.isinf(float(x)) for x in values):
        raise _bad(f"infinite value in {tuple(values)}", where)
    _check_text(pos.comment, f"{where} comment", None, '"]')
    if pos.comment != pos.comment.strip():
        raise _bad(f"comment {pos.comment!r} has surrounding spaces", f"{where} comment")
    if isinstance(pos, CartesianPosition):
        _check_text(pos.config, f"{where} CONFIG", None, "'")


def write_ls(program: TPProgram, *, created: datetime | None = None) -> str:
    """The .LS text of ``program`` (CRLF line endings; ``created`` defaults to now).

    CREATE and MODIFIED are both ``created`` (to the second). Raises ``InputFormatError`` for
    what cannot be written at all (invalid name, unknown unit, a comment with ``"``, duplicate
    position indices, ...); limits, speeds and frames are :func:`validate`'s job.
    """
    check_program_name(program.name)
    _check_text(program.comment, "COMMENT", None, '"')
    _check_text(program.default_group, "DEFAULT_GROUP", None, ";")
    when = (created or datetime.now()).strftime("DATE %y-%m-%d  TIME %H:%M:%S")
    attrs = dict(program.attributes)
    for key in attrs:
        if not re.fullmatch(r"[A-Z_][A-Z0-9_]*", key):
            raise _bad(f"{key!r} is not an /ATTR field name", "attributes", None,
                       "upper-case letters, digits and _")
        if key in _COMPUTED or key in _OWN_FIELDS:
            raise _bad(f"{key} is set by the writer, not through attributes", "attributes")
        _check_text(f"{key}{attrs[key]}", f"attributes[{key}]", None, ";")
    subtype = attrs.pop(SUBTYPE_KEY, "")
    fixed = {k: attrs.pop(k, v) for k, v in _ATTR_DEFAULTS.items()}
    tcd = {k: attrs.pop(k, v) for k, v in _TCD_DEFAULTS.items()}

    positions = program.positions
    seen: dict[int, int] = {}
    for key, pos in positions.items():
        _check_position(key, pos)
        if pos.index in seen:
            raise _bad(f"P[{pos.index}] is stored twice (keys {seen[pos.index]} and {key})",
                       "positions")
        seen[pos.index] = key
    if any(k != p.index for k, p in positions.items()):
        positions = {p.index: p for p in positions.values()}

    mn: list[str] = []
    for n, item in enumerate(program.body, 1):
        prefix = f"{n:4d}:"
        if isinstance(item, Motion):
            first, *second = _motion_text(item, n, positions)
            mn.append(f"{prefix}{first}" + ("" if second else " ;"))
            mn.extend(f"{' ' * (len(prefix) - 1)}:  {s} ;" for s in second)
        elif isinstance(item, Instruction):
            _check_text(item.text, "instruction", n)
            text = item.text.strip()
            mn.append(f"{prefix}{text} ;" if _MOTION_START.match(text) else f"{prefix}  {text} ;")
        else:
            raise _bad(f"{type(item).__name__} is neither a Motion nor an Instruction", "body", n)

    out = [f"/PROG  {program.name}" + (f"\t{subtype}" if subtype else ""), "/ATTR",
           _attr_line("OWNER", fixed["OWNER"]), _attr_line("COMMENT", f'"{program.comment}"'),
           _attr_line("PROG_SIZE", "0"), _attr_line("CREATE", when),
           _attr_line("MODIFIED", when), _attr_line("FILE_NAME", fixed["FILE_NAME"]),
           _attr_line("VERSION", fixed["VERSION"]),
           _attr_line("LINE_COUNT", str(len(program.body))), _attr_line("MEMORY_SIZE", "0"),
           _attr_line("PROTECT", fixed["PROTECT"])]
    items = list(tcd.items())
    for i, (k, v) in enumerate(items):
        lead = "TCD:  " if i == 0 else "      "
        out.append(f"{lead}{k:<14}= {v}" + (";" if i == len(items) - 1 else ","))
    out += [_attr_line("DEFAULT_GROUP", program.default_group),
            _attr_line("CONTROL_CODE", fixed["CONTROL_CODE"])]
    out += [_attr_line(k, v) for k, v in attrs.items()]
    if program.appl is not None:
        for line in program.appl:
            _check_text(line, "/APPL", None)
        out += ["/APPL", *program.appl]
    out += ["/MN", *mn, "/POS"]
    for index in sorted(positions):
        out += _position_lines(positions[index])
    out.append("/END")
    return _CRLF.join(out) + _CRLF


# --- parser -----------------------------------------------------------------------------------

_SECTIONS = ("/PROG", "/ATTR", "/APPL", "/MN", "/POS", "/END")
_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d{1,3})?"
_NUM_RE = re.compile(_NUM + r"\Z")
_INT_RE = re.compile(r"\d{1,9}\Z")
_PROG_RE = re.compile(r"/PROG\s+(\S+)(?:\s+(\S+))?\s*\Z", re.I)
_ATTR_RE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*?)\s*;\s*\Z")
_TCD_ITEM = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(\S*)\Z")
_PREFIX = re.compile(r"\s*(\w*)\s*:(.*)\Z", re.S)
_CONT = re.compile(r"\s*:(.*)\Z", re.S)
_READ_NAME = re.compile(r"[A-Za-z_\-][A-Za-z0-9_\-]*")   # what controllers write (-BCKEDT-, _TMP)
_UNTAUGHT = re.compile(r"\*+\Z")                          # '*' or '********': never taught
_SPEED_RE = re.compile(r"(\d{1,12}(?:\.\d*)?|\.\d+)(%|msec|sec|mm/sec|deg/sec|cm/min|inch/min)\Z",
                       re.I)
_REG_SPEED = re.compile(r"A?R\[[^\]]*\](%|msec|sec|mm/sec|deg/sec|cm/min|inch/min)\Z", re.I)
_NAMED_SPEEDS = frozenset({"MAX_SPEED", "WELD_SPEED"})
_P_REF = re.compile(r"P\[\s*(\d{1,9})\s*(?::([^\]]*))?\]\Z")
_REG_TARGET = re.compile(r"(?:PR\[.*\]|P\[\s*A?R\[.*\]\s*\])\Z")
_FRAME_SET = re.compile(r"(UFRAME_NUM|UTOOL_NUM)\s*=\s*(.*)\Z", re.I)
_POS_HEAD = re.compile(r"P\[\s*(\d{1,9})\s*(?::\s*(\"[^\"]*\"|[^\]\"]*))?\]\s*\{\s*\Z")
_POS_ITEM = re.compile(r"([A-Za-z]+\d*)\s*[:=]\s*(.*?)\s*\Z", re.S)
_VALUE_UNIT = re.compile(r"(\S+?)\s*(mm|deg)?\Z")


def _split_top(text: str, sep: str | None) -> list[str] | None:
    """Split at ``sep`` (None: whitespace) outside brackets/parentheses and quotes.

    Returns None when brackets are unbalanced. Quotes only count outside brackets, so a
    comment like ``P[1:don't]`` stays one token.
    """
    out: list[str] = []
    cur: list[str] = []
    depth = 0
    quote = ""
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = ""
            continue
        if depth == 0 and ch in "'\"":
            quote = ch
        elif ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
            if depth < 0:
                return None
        is_sep = ch.isspace() if sep is None else ch == sep
        if is_sep and depth == 0:
            if cur or sep is not None:
                out.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    if depth or quote:
        return None
    if cur or sep is not None:
        out.append("".join(cur))
    return out


def _unquote(text: str, q: str = '"') -> str:
    return text[1:-1] if len(text) >= 2 and text[0] == q and text[-1] == q else text


@dataclass
class _Parser:
    """One parse: the file name for messages and the lines of each section."""

    path: str | None

    def err(self, problem: str, line: int | None, field: str | None = None,
            expected: str | None = None) -> InputFormatError:
        return InputFormatError(problem, path=self.path, line=line, field=field,
                                expected=expected)

    def int_(self, text: str, line: int, field: str) -> int:
        t = text.strip()
        if not _INT_RE.match(t):
            raise self.err(f"{text!r} is not a non-negative integer", line, field,
                           "up to 9 digits")
        return int(t)

    # sections ---------------------------------------------------------------------------------

    def split_sections(self, text: str) -> tuple[dict[str, list[tuple[int, str]]], int]:
        lines = re.split(r"\r\n|\r|\n", text.removeprefix("\ufeff"))
        sections: dict[str, list[tuple[int, str]]] = {}
        current = ""
        order = -1
        for n, raw in enumerate(lines, 1):
            s = raw.strip()
            if current == "/END":
                if s:
                    raise self.err(f"text after /END: {s[:40]!r}", n, "section")
                continue
            if s.startswith("/") and not s.startswith("//"):
                head = s.split()[0].upper()
                if head not in _SECTIONS:
                    raise self.err(f"unknown section {head!r}", n, "section",
                                   "/PROG, /ATTR, /APPL, /MN, /POS or /END")
                if head == "/APPL" and current == "/APPL":
                    continue                      # some exports repeat the /APPL tag
                k = _SECTIONS.index(head)
                if head in sections:
                    raise self.err(f"section {head} appears twice", n, "section")
                if k <= order:
                    raise self.err(f"section {head} after {current}", n, "section",
                                   "the order /PROG, /ATTR, /APPL, /MN, /POS, /END")
                if current == "" and head != "/PROG":
                    raise self.err(f"{head} before /PROG", n, "section",
                                   "'/PROG  NAME' as the first line")
                order, current = k, head
                sections[head] = [(n, raw)]       # the header line itself first
                continue
            if current == "":
                if s:
                    raise self.err(f"{s[:40]!r} before /PROG", n, "section",
                                   "'/PROG  NAME' as the first line")
                continue
            sections[current].append((n, raw))
        last = len(lines)
        if "/PROG" not in sections:
            raise self.err("no /PROG line", last, "section", "'/PROG  NAME' as the first line")
        for need in ("/MN", "/END"):
            if need not in sections:
                raise self.err(f"no {need} section", last, "section")
        return sections, last

    def prog(self, line: tuple[int, str]) -> tuple[str, str]:
        n, raw = line
        m = _PROG_RE.match(raw.strip())
        if not m or not _READ_NAME.fullmatch(m.group(1)):
            raise self.err(f"{raw.strip()!r} is not a program line", n, "/PROG",
                           "'/PROG  NAME' with letters, digits, _ and - (what we write starts "
                           "with a letter; controller-made names may start with _ or -)")
        return m.group(1).upper(), m.group(2) or ""

    def attr(self, lines: list[tuple[int, str]]) -> tuple[str, str, dict[str, str]]:
        comment, group, attrs = "", "1,*,*,*,*", {}
        seen: set[str] = set()
        i = 0
        while i < len(lines):
            n, raw = lines[i]
            i += 1
            s = raw.strip()
            if not s:
                continue
            if s.upper().startswith("TCD:"):
                parts, last = [s[4:].strip()], n
                while not parts[-1].endswith(";"):
                    if not parts[-1].endswith(",") or i >= len(lines):
                        raise self.err(f"TCD entry {parts[-1][:40]!r} does not end with ',' "
                                       "or ';'", last, "TCD", "the last one ending with ';'")
                    last, nxt = lines[i]
                    parts.append(nxt.strip())
                    i += 1
                joined = " ".join(parts).rstrip()[:-1]
                for item in joined.split(","):
                    m = _TCD_ITEM.match(item.strip())
                    if not m:
                        raise self.err(f"{item.strip()!r} is not a TCD entry", n, "TCD",
                                       "NAME = value")
                    key, value = m.group(1).upper(), m.group(2)
                    if key in seen:
                        raise self.err(f"{key} given twice", last, "TCD")
                    seen.add(key)
                    if _ALL_DEFAULTS.get(key) != value:
                        attrs[key] = value
                continue
            m = _ATTR_RE.match(s)
            if not m:
                raise self.err(f"{s[:60]!r} is not an /ATTR field", n, "/ATTR", "KEY = value;")
            key, value = m.group(1).upper(), m.group(2)
            if key in seen:
                raise self.err(f"{key} given twice", n, "/ATTR")
            seen.add(key)
            if key == "COMMENT":
                comment = _unquote(value)
            elif key == "DEFAULT_GROUP":
                group = re.sub(r"\s+", "", value)
            elif key in _COMPUTED:
                continue
            elif _ALL_DEFAULTS.get(key) != value:
                attrs[key] = value
        return comment, group, attrs

    # /MN --------------------------------------------------------------------------------------

    def statements(self, lines: list[tuple[int, str]]) -> list[tuple[int, str]]:
        """(file line, statement text without number and final ';') of each /MN line."""
        out = []
        i = 0
        while i < len(lines):
            n, raw = lines[i]
            i += 1
            s = raw.strip()
            if not s:
                continue
            m = _PREFIX.match(s)
            if m:
                if m.group(1) and not m.group(1).isdigit():
                    raise self.err(f"{m.group(1)!r} is not a line number", n, "line number",
                                   "digits before ':'")
                s = m.group(2).strip()
            if s.startswith("//"):                # commented-out line, kept verbatim
                out.append((n, s[:-1].rstrip() if s.endswith(";") else s))
                continue
            # a statement without its ' ;' goes on over continuation lines ':  ...' (no line
            # number): the second line of a circular move, or a long line the controller wrapped
            while not s.endswith(";"):
                nxt = lines[i] if i < len(lines) else None
                m2 = _CONT.match(nxt[1]) if nxt else None
                if nxt is None or m2 is None:
                    toks = _split_top(s, None)
                    if toks and len(toks) == 2 and toks[0] == "C":
                        raise self.err("circular motion: its second line is missing", n, "C",
                                       "a next line ':  P[n] speed termination ;'")
                    raise self.err(f"{s[:60]!r} does not end with ' ;'", n, "line end",
                                   "' ;' or a continuation line ':  ...' next")
                i += 1
                s = f"{s} {m2.group(1).strip()}".rstrip()
            out.append((n, s[:-1].rstrip()))
        return out

    def target(self, tok: str, n: int, field: str) -> tuple[int, str] | None:
        """(index, comment) of ``P[n:comment]``; None for register targets (PR[], P[R[]])."""
        m = _P_REF.match(tok)
        if m:
            return int(m.group(1)), _unquote((m.group(2) or "").strip())
        if _REG_TARGET.match(tok):
            return None
        raise self.err(f"{tok!r} is not a position", n, field, "P[n], P[n:comment] or PR[n]")

    def speed(self, tok: str, n: int) -> tuple[float, SpeedUnit] | None:
        m = _SPEED_RE.match(tok)
        if m:
            unit = m.group(2).lower()
            return float(m.group(1)), unit  # type: ignore[return-value]
        if _REG_SPEED.match(tok) or tok.upper() in _NAMED_SPEEDS:
            return None
        raise self.err(f"{tok!r} is not a speed", n, "speed",
                       f"a number with {_UNIT_LIST}")

    def motion(self, text: str, n: int, mn_line: int,
               comments: dict[int, str]) -> Motion | Instruction:
        toks = _split_top(text, None)
        if toks is None:
            raise self.err(f"unbalanced brackets in {text[:60]!r}", n, "motion")
        kind = toks[0]
        npos = 2 if kind == "C" else 1
        if len(toks) < 1 + npos:
            raise self.err(f"{kind} motion without a position", n, "position", "P[n]")
        if len(toks) < 2 + npos:
            raise self.err(f"{kind} motion without a speed", n, "speed",
                           f"a number with {_UNIT_LIST}")
        if len(toks) < 3 + npos:
            raise self.err(f"{kind} motion without a termination", n, "termination",
                           "FINE or CNTn")
        fields = ("via", "position") if kind == "C" else ("position",)
        targets = [self.target(t, n, f) for t, f in zip(toks[1:1 + npos], fields, strict=True)]
        speed = self.speed(toks[1 + npos], n)
        term = toks[2 + npos].upper()
        rest = toks[3 + npos:]
        modelled = kind in ("J", "L", "C") and speed is not None and None not in targets
        cnt: int | None = None
        if term == "FINE":
            pass
        elif re.fullmatch(r"CNT\d{1,9}", term):
            cnt = int(term[3:])
        elif term == "CNT" and rest and re.fullmatch(r"A?R\[.*\]", rest[0]):
            rest, modelled = rest[1:], False
        elif re.fullmatch(r"C[RD]\d{1,9}", term):
            modelled = False
        else:
            raise self.err(f"{toks[2 + npos]!r} is not a termination", n, "termination",
                           "FINE, CNTn (n = 0..100) or CNT R[n]")
        acc: int | None = None
        options: list[str] = []
        for tok in rest:
            if re.fullmatch(r"ACC\d{1,9}", tok, re.I):
                if acc is not None:
                    raise self.err(f"second ACC option {tok!r}", n, "ACC", "at most one ACC")
                acc = int(tok[3:])
            else:
                options.append(tok)
        if not modelled:
            if kind == "C":
                raise self.err("circular motion with a PR[]/register target, a register speed "
                               "or CNT R[] is not supported", n, "C",
                               "C P[n] / P[m] with a numeric speed and FINE/CNTn")
            return Instruction(" ".join(toks), line=mn_line)
        for t in targets:
            if t is not None and t[1]:
                comments.setdefault(t[0], t[1])
        assert speed is not None
        idx = [t[0] for t in targets if t is not None]
        return Motion(kind=kind, position=idx[-1], speed=speed[0], unit=speed[1],  # type: ignore[arg-type]
                      cnt=cnt, acc=acc, via=idx[0] if kind == "C" else None, line=mn_line,
                      options=tuple(options))

    def instruction(self, text: str, n: int, mn_line: int) -> Instruction:
        if _GLUED_MOTION.match(text):      # e.g. `JP[2] 1.000sec CNT100`: not TP, not a move
            raise self.err(f"{text[:60]!r} is not a TP statement", n, "motion",
                           f"a space after the motion type ({text[0]} P[n] ...)")
        if not (text.startswith("!") or text.startswith("//")):
            if _split_top(text, None) is None:
                raise self.err(f"unbalanced brackets or quotes in {text[:60]!r}", n,
                               "instruction")
            m = _FRAME_SET.match(text)
            if m:
                value = m.group(2).strip()
                if not (_INT_RE.match(value) or re.fullmatch(r"A?R\[[^\]]*\]", value)):
                    raise self.err(f"{value!r} is not a frame number", n, m.group(1).upper(),
                                   "an integer or R[n]")
        return Instruction(text, line=mn_line)

    def mn(self, lines: list[tuple[int, str]],
           comments: dict[int, str]) -> tuple[Motion | Instruction, ...]:
        body: list[Motion | Instruction] = []
        for k, (n, text) in enumerate(self.statements(lines), 1):
            if _MOTION_START.match(text):
                body.append(self.motion(text, n, k, comments))
            else:
                body.append(self.instruction(text, n, k))
        return tuple(body)

    # /POS -------------------------------------------------------------------------------------

    def value(self, key: str, text: str, n: int, where: str, want: str | None = None) -> float:
        want = want or ("mm" if key in "XYZ" else "deg")
        m = _VALUE_UNIT.match(text)
        if not m:
            raise self.err(f"{text[:40]!r} is not a value", n, f"{where}.{key}",
                           f"a number or * followed by {want}")
        value, unit = m.group(1), m.group(2)
        if unit is not None and unit != want:
            raise self.err(f"{key} in {unit}", n, f"{where}.{key}",
                           f"{want} (linear axes are not supported)" if key[0] == "J" else want)
        if _UNTAUGHT.match(value):
            return math.nan
        if not _NUM_RE.match(value):
            raise self.err(f"{value!r} is not a number", n, f"{where}.{key}",
                           f"a number or * in {want}")
        return float(value)

    def block(self, head: tuple[int, int, str], lines: list[tuple[int, str]],
              end_line: int) -> Position:
        _, index, comment = head
        where = f"P[{index}]"
        found: dict[str, float | int | str | None] = {}
        extended: dict[int, tuple[float, str]] = {}
        others: dict[int, list[str]] = {}       # GP2.. lines, verbatim (not modelled)
        group, gp1 = 0, False
        for n, raw in lines:
            s = raw.strip()
            if not s:
                continue
            g = re.fullmatch(r"GP(\d{1,2})\s*:(.*)", s, re.I | re.S)
            if g:
                k = int(g.group(1))
                if k > 1 and not gp1:
                    raise self.err(f"motion group GP{k} before GP1", n, where,
                                   "GP1: first (the robot), then GP2:, GP3: ...")
                if k < 1 or k == group or k in others or (k == 1 and group):
                    raise self.err(f"motion group GP{g.group(1)} out of order or repeated", n,
                                   where, "GP1: first, then GP2:, GP3: ... once each")
                group, gp1 = k, gp1 or k == 1
                if k > 1:
                    others[k] = []
                s = g.group(2).strip()
                if not s:
                    continue
            if group > 1:
                if _split_top(s, ",") is None:
                    raise self.err(f"unbalanced quotes or brackets in {s[:60]!r}", n,
                                   f"{where} GP{group}")
                others[group].append(s)
                continue
            items = _split_top(s, ",")
            if items is None:
                raise self.err(f"unbalanced quotes or brackets in {s[:60]!r}", n, where)
            for item in (it.strip() for it in items):
                if not item:
                    continue
                m = _POS_ITEM.match(item)
                if not m:
                    raise self.err(f"{item[:40]!r} is not a position entry", n, where,
                                   "NAME = value unit, UF : n, UT : n or CONFIG : '...'")
                key, text = m.group(1).upper(), m.group(2)
                if key in found:
                    raise self.err(f"{key} given twice", n, f"{where}.{key}")
                if key in ("UF", "UT"):
                    found[key] = (None if text.strip().upper() == "F"
                                  else self.int_(text, n, f"{where}.{key}"))
                elif key == "CONFIG":
                    if not (len(text) >= 2 and text[0] == text[-1] == "'"):
                        raise self.err(f"{text!r} is not a quoted CONFIG", n, f"{where}.CONFIG",
                                       "CONFIG : 'N U T, 0, 0, 0'")
                    found[key] = text[1:-1].strip()
                elif re.fullmatch(r"J[1-6]|[XYZWPR]", key):
                    found[key] = self.value(key, text, n, where)
                elif re.fullmatch(r"E\d{1,2}", key):
                    e = int(key[1:])
                    m_e = _VALUE_UNIT.match(text)
                    unit = (m_e.group(2) if m_e else None) or "mm"
                    if e < 1 or e in extended:
                        raise self.err(f"extended axis {key} repeated or numbered 0", n,
                                       f"{where}.{key}")
                    extended[e] = (self.value(key, text, n, where, unit), unit)
                elif re.fullmatch(r"J\d+", key):
                    raise self.err(f"axis {key} is not supported", n, f"{where}.{key}",
                                   "J1..J6 (extended axes of group 1 as E1, E2, ...)")
                else:
                    raise self.err(f"unknown entry {key!r}", n, where,
                                   "UF, UT, CONFIG, J1..J6, X, Y, Z, W, P, R")
        joints = [f"J{i}" for i in range(1, 7)]
        cart = list("XYZWPR")
        has_j = any(k in found for k in joints)
        has_c = any(k in found for k in cart)
        if has_j and has_c:
            raise self.err("joint and Cartesian values mixed", end_line, where)
        if not gp1:
            raise self.err("no GP1: group", end_line, where, "'GP1:' before the values")
        if sorted(extended) != list(range(1, len(extended) + 1)):
            raise self.err(f"extended axes {sorted(extended)} are not E1..En", end_line, where)
        ext = tuple(extended[k] for k in sorted(extended))
        grp = tuple((k, tuple(v)) for k, v in sorted(others.items()))
        names = joints if has_j or not has_c else cart
        for k in ("UF", "UT", *names):
            if k not in found:
                raise self.err(f"{k} is missing", end_line, where)
        vals = tuple(float(found[k]) for k in names)  # type: ignore[arg-type]
        uf, ut = found["UF"], found["UT"]
        if has_c:
            if "CONFIG" not in found:
                raise self.err("Cartesian position without CONFIG", end_line, where,
                               "CONFIG : 'N U T, 0, 0, 0'")
            return CartesianPosition(index, vals, config=str(found["CONFIG"]),  # type: ignore[arg-type]
                                     uframe=uf, utool=ut, comment=comment,  # type: ignore[arg-type]
                                     extended=ext, groups=grp)
        if "CONFIG" in found:
            raise self.err("CONFIG in a joint position", end_line, f"{where}.CONFIG")
        return JointPosition(index, vals, uframe=uf, utool=ut, comment=comment,  # type: ignore[arg-type]
                             extended=ext, groups=grp)

    def pos(self, lines: list[tuple[int, str]]) -> dict[int, Position]:
        out: dict[int, Position] = {}
        head: tuple[int, int, str] | None = None
        inner: list[tuple[int, str]] = []
        for n, raw in lines:
            s = raw.strip()
            if head is None:
                if not s:
                    continue
                m = _POS_HEAD.match(s)
                if not m:
                    raise self.err(f"{s[:40]!r} is not the start of a position", n, "/POS",
                                   "P[n]{ or P[n:\"comment\"]{")
                index = int(m.group(1))
                if index in out:
                    raise self.err(f"P[{index}] is defined twice", n, f"P[{index}]")
                head, inner = (n, index, _unquote((m.group(2) or "").strip())), []
            elif re.fullmatch(r"\}\s*;", s):
                pos = self.block(head, inner, n)
                out[pos.index] = pos
                head = None
            else:
                inner.append((n, raw))
        if head is not None:
            raise self.err(f"P[{head[1]}]{{ is not closed with '}};'", head[0], f"P[{head[1]}]")
        return out


def parse_ls(text: str, path: str | Path | None = None) -> TPProgram:
    """Parse .LS text into a :class:`TPProgram` (``path`` is only used in error messages).

    The name is upper-cased (the controller does the same). /ATTR fields equal to the writer's
    defaults and the computed ones (PROG_SIZE, CREATE, MODIFIED, LINE_COUNT, MEMORY_SIZE) are
    not kept. Motion lines with PR[] targets, register or named speeds, ``CNT R[n]``, CR/CD, or
    kinds A/S are kept verbatim as :class:`Instruction` (motion letter first); ``ACCn`` goes to
    ``Motion.acc`` and any other option verbatim to ``Motion.options``. ``*`` values become
    ``math.nan``. A position comment given only in /MN (``P[3:text]``) is kept on the position.
    Raises ``InputFormatError`` (file, line, field) for anything malformed.
    """
    p = _Parser(None if path is None else str(path))
    sections, _ = p.split_sections(text)
    name, subtype = p.prog(sections["/PROG"][0])
    if len(sections["/PROG"]) > 1:
        extra = next(((n, r) for n, r in sections["/PROG"][1:] if r.strip()), None)
        if extra is not None:
            raise p.err(f"{extra[1].strip()[:40]!r} after /PROG", extra[0], "section",
                        "/ATTR next")
    comment, group, attrs = p.attr(sections.get("/ATTR", [(0, "")])[1:])
    if subtype:
        attrs[SUBTYPE_KEY] = subtype
    appl = tuple(raw for _, raw in sections["/APPL"][1:]) if "/APPL" in sections else None
    comments: dict[int, str] = {}
    body = p.mn(sections["/MN"][1:], comments)
    positions = p.pos(sections["/POS"][1:]) if "/POS" in sections else {}
    for index, text_ in comments.items():
        if index in positions and not positions[index].comment:
            positions[index] = replace(positions[index], comment=text_)
    return TPProgram(name=name, body=body, positions=positions, comment=comment,
                     attributes=attrs, default_group=group, appl=appl)


def load_ls(path: str | Path) -> TPProgram:
    """Read and parse an .LS file (UTF-8/ASCII; other bytes are read as Latin-1)."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputFormatError("no such file", path=path) from None
    except IsADirectoryError:
        raise InputFormatError("a folder, not a program", path=path,
                               expected="an .LS file") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return parse_ls(text, path)


# --- validator --------------------------------------------------------------------------------

Severity = Literal["error", "warning"]


@dataclass(frozen=True)
class Problem:
    """One finding: ``line`` is the /MN line number (1-based; 0 = not tied to a line)."""

    line: int
    field: str
    message: str
    severity: Severity = "error"

    def __str__(self) -> str:
        where = f"line {self.line}: " if self.line else ""
        tag = " (warning)" if self.severity == "warning" else ""
        return f"{where}field {self.field}: {self.message}{tag}"


@dataclass(frozen=True)
class ValidationReport:
    """Result of :func:`validate`: ``ok`` is True when there is no error (warnings allowed)."""

    ok: bool
    problems: tuple[Problem, ...]

    @property
    def errors(self) -> tuple[Problem, ...]:
        return tuple(p for p in self.problems if p.severity == "error")

    @property
    def warnings(self) -> tuple[Problem, ...]:
        return tuple(p for p in self.problems if p.severity == "warning")

    def __str__(self) -> str:
        head = "ok" if self.ok else f"{len(self.errors)} error(s)"
        return "\n".join([f"{head}, {len(self.warnings)} warning(s)",
                          *(f"  {p}" for p in self.problems)])


class ProgramValidationError(HumrepError):
    """A program failed :func:`validate` and was not written; ``report`` has every problem."""

    def __init__(self, name: str, report: ValidationReport) -> None:
        self.report = report
        errs = report.errors
        shown = "; ".join(str(p) for p in errs[:3])
        more = f"; and {len(errs) - 3} more" if len(errs) > 3 else ""
        super().__init__(f"program {name} fails validation ({len(errs)} error(s)): "
                         f"{shown}{more}")


_CONTROL_FLOW = re.compile(r"(JMP|IF|SELECT|CALL|RUN|FOR|ENDFOR)\b", re.I)
_SEGMENT_ATOL_DEG = 1e-9   # float slack when comparing limits converted rad -> deg


class _Findings:
    def __init__(self) -> None:
        self.items: list[Problem] = []

    def error(self, line: int, field: str, message: str) -> None:
        self.items.append(Problem(line, field, message, "error"))

    def warn(self, line: int, field: str, message: str) -> None:
        self.items.append(Problem(line, field, message, "warning"))


_CALL = re.compile(r"(?:.*[,\s])?CALL\s+([^\s(;]+)", re.I)
_MOTION_P_REF = re.compile(r"(?<![A-Za-z])P\[\s*(\d{1,9})\s*[:\]]")
AFTER_CALL = "CALL"
"""Frame state after ``CALL X``: X may have set UTOOL_NUM/UFRAME_NUM, so it is unknown."""


def _frame_state(body: Iterable[Motion | Instruction],
                 state: dict[str, int | str | None]) -> dict[str, int | str | None]:
    """UFRAME_NUM/UTOOL_NUM after running ``body`` ("?" = set from a register,
    :data:`AFTER_CALL` = unknown after a ``CALL``)."""
    state = dict(state)
    for item in body:
        if isinstance(item, Instruction):
            text = item.text.strip()
            if text.startswith(("!", "//")):
                continue
            m = _FRAME_SET.match(text)
            if m:
                v = m.group(2).strip()
                state[m.group(1).upper()] = int(v) if _INT_RE.match(v) else "?"
            elif _CALL.match(text):
                state = dict.fromkeys(state, AFTER_CALL)
    return state


def _last_joint_pose(program: TPProgram) -> NDArray[np.float64] | None:
    for item in reversed(program.body):
        if isinstance(item, Motion):
            p = program.positions.get(item.position)
            return np.array(p.joints_deg, dtype=float) if isinstance(p, JointPosition) else None
        if isinstance(item, Instruction) and _MOTION_START.match(item.text):
            return None
    return None


def _check_cartesian(pos: CartesianPosition, where: str, line: int, f: _Findings,
                     limits: JointLimits, tools: Mapping[int, ArrayLike] | None) -> None:
    if pos.uframe != 0 or (pos.utool != 0 and (tools is None or pos.utool not in tools)):
        f.warn(line, where, f"Cartesian target in UF {pos.uframe}/UT {pos.utool} not checked "
               "for reachability (only UF 0 with UT 0 or a UT given in tools= can be)")
        return
    T_tool0_tcp = np.eye(4) if pos.utool == 0 else np.asarray(tools[pos.utool], dtype=float)  # type: ignore[index]
    with np.errstate(all="ignore"):            # absurd coordinates just come out unreachable
        T_base_tool0 = from_xyzwpr(pos.xyzwpr) @ inv(T_tool0_tcp)
        status = ik(replace(m20ia(), limits=limits), T_base_tool0).status[0]
    if (status == 0).any():
        return
    if (status & UNREACHABLE).all():
        f.error(line, where, f"Cartesian target {pos.xyzwpr} is out of reach")
    elif ((status & (UNREACHABLE | OUT_OF_LIMITS)) != 0).all():
        f.error(line, where, f"Cartesian target {pos.xyzwpr} is reachable only outside the "
                "joint limits")
    else:
        f.warn(line, where, f"Cartesian target {pos.xyzwpr} is reachable only at a singularity")


def validate(program: TPProgram, *, limits: JointLimits | None = None,
             init: TPProgram | None = None, start_tolerance_deg: float = 0.01,
             tools: Mapping[int, ArrayLike] | None = None, itp_ms: float | None = 8.0,
             max_name_length: int = MAX_NAME_LENGTH) -> ValidationReport:
    """Check a program against the controller's rules and the robot's limits.

    Errors (``ok`` False): invalid name or comment; motion with DEFAULT_GROUP not using group 1;
    speed unit not allowed for the motion kind (J: %, sec, msec; L/C: mm/sec, cm/min, inch/min,
    deg/sec, sec, msec); speed not > 0, ``%`` not an integer 1..100, ``msec`` not an integer
    1..32000; CNT not 0..100; ACC outside 1..150; a target or via P[] missing from /POS; two
    positions with the same index; joint values unset (``*``) or outside the position limits
    (controller convention, deg, vs ``limits`` in rad); Cartesian targets out of reach (IK, when
    UF 0 and the UT is 0 or in ``tools``: UT number → 4x4 ``T_tool0_tcp`` in m); the frame of a
    position (UF/UT in /POS) differing from the UFRAME_NUM/UTOOL_NUM in force on that line;
    time-based segments (``sec``/``msec``) whose average joint speed |ΔJ|/Δt exceeds a joint's
    velocity limit, with the J3 limit applied to FANUC J3 and, when
    ``limits.j3_velocity_on_urdf_too``, also to URDF θ3 = J3 + J2 (the average is a lower bound
    on the peak, and for L/C moves the joint change is a lower bound on the joint travel); with
    ``init``, the first target differing from INIT's last pose by more than
    ``start_tolerance_deg`` on any joint (our motion programs start with a move to the start
    pose that INIT reached; the first segment's speed is then checked from that pose, and the
    frame numbers INIT set are the ones in force).

    Warnings: ACC above 100; segment times not a multiple of ``itp_ms`` (a vendor note says
    the controller rounds them up); things not checked offline (register/PR motions, Cartesian
    targets without a known tool, segments from an unknown pose, frames set from registers or
    never set, control flow: segments are checked in program order); unused positions.
    """
    f = _Findings()
    limits = limits if limits is not None else m20ia().limits
    lo, hi = np.degrees(limits.lower), np.degrees(limits.upper)
    vmax = np.degrees(limits.velocity)

    try:
        check_program_name(program.name, max_length=max_name_length)
    except InputFormatError as exc:
        if (program.name[:1] in "_-" and _READ_NAME.fullmatch(program.name)
                and len(program.name) <= max_name_length):
            f.warn(0, "name", f"{program.name!r} is a controller-made name (starts with "
                   f"{program.name[0]!r}); humrep writes only names A-Z, 0-9, _ starting with "
                   "a letter, so it will not save this program under it")
        else:
            f.error(0, "name", exc.problem)
    if '"' in program.comment or not program.comment.isascii():
        f.error(0, "COMMENT", f"{program.comment!r} has '\"' or non-ASCII characters")

    body = program.body
    motions = [(n, b) for n, b in enumerate(body, 1) if isinstance(b, Motion)]
    if motions and program.default_group.split(",")[0].strip() != "1":
        f.error(0, "DEFAULT_GROUP", f"{program.default_group!r} does not include group 1 but "
                "the program moves the robot")

    # positions ------------------------------------------------------------------------------
    first_use: dict[int, int] = {}
    for n, m in motions:
        for idx in (m.via, m.position):
            if idx is not None:
                first_use.setdefault(idx, n)
    for n, item in enumerate(body, 1):     # register-speed/-termination moves use their P[] too
        if isinstance(item, Instruction) and _MOTION_START.match(item.text):
            for ref in _MOTION_P_REF.findall(item.text):
                first_use.setdefault(int(ref), n)
    first_use = dict(sorted(first_use.items(), key=lambda kv: kv[1]))
    by_index: dict[int, list[int]] = {}
    for key, pos in program.positions.items():
        by_index.setdefault(pos.index, []).append(key)
    for index, keys in by_index.items():
        if len(keys) > 1 or keys[0] != index:
            f.error(first_use.get(index, 0), f"P[{index}]",
                    f"stored under keys {sorted(keys)}: duplicate or mismatched index")
    for pos in program.positions.values():
        where, line = f"P[{pos.index}]", first_use.get(pos.index, 0)
        if pos.index < 1:
            f.error(line, where, "position index must be >= 1")
        if not pos.comment.isascii() or any(c in pos.comment for c in '"]\r\n'):
            f.error(line, f"{where} comment", f"{pos.comment!r} has '\"', ']' or non-ASCII")
        used = pos.index in first_use
        if isinstance(pos, JointPosition):
            v = np.asarray(pos.joints_deg, dtype=float)
            if not used and not np.isfinite(v).all():
                f.warn(0, where, "untaught (*) but no motion uses it")
            for j in range(6):
                if not math.isfinite(v[j]):
                    if used:
                        f.error(line, f"{where}.J{j + 1}", "value unset (* / untaught) or not "
                                "finite: a motion moves to it")
                elif v[j] < lo[j] - _SEGMENT_ATOL_DEG or v[j] > hi[j] + _SEGMENT_ATOL_DEG:
                    f.error(line, f"{where}.J{j + 1}",
                            f"J{j + 1} = {v[j]:.6f} deg is outside {lo[j]:.3f}..{hi[j]:.3f} deg")
        else:
            if not all(math.isfinite(x) for x in pos.xyzwpr):
                if used:
                    f.error(line, where, "Cartesian value unset (* / untaught) or not finite: "
                            "a motion moves to it")
                else:
                    f.warn(0, where, "untaught (*) but no motion uses it")
            else:
                _check_cartesian(pos, where, line, f, limits, tools)
    beyond = [p.index for p in program.positions.values() if p.extended or p.groups]
    if beyond:
        f.warn(first_use.get(beyond[0], 0), "/POS", "extended axes (E1..) or motion groups "
               f"other than GP1 in {sorted(beyond)[:10]} are kept but not checked: the checks "
               "are for a single M-20iA (group 1, J1..J6) only")
    extra_groups = [k + 1 for k, g in enumerate(program.default_group.split(",")[1:], 1)
                    if g.strip() not in ("*", "")]
    if extra_groups:
        f.warn(0, "DEFAULT_GROUP", f"{program.default_group!r} also moves group(s) "
               f"{extra_groups}, which are not checked (a single M-20iA: group 1 only)")
    unused = sorted(set(by_index) - set(first_use))
    if unused:
        f.warn(0, "/POS", f"positions not used by any motion: {unused[:10]}"
               + (" ..." if len(unused) > 10 else ""))

    # INIT and initial state ------------------------------------------------------------------
    state: dict[str, int | str | None] = {"UFRAME_NUM": None, "UTOOL_NUM": None}
    prev: NDArray[np.float64] | None = None
    if init is not None:
        state = _frame_state(init.body, state)
        prev = _last_joint_pose(init)
        first = motions[0] if motions else None
        target = program.positions.get(first[1].position) if first else None
        if prev is None or first is None or not isinstance(target, JointPosition):
            f.warn(first[0] if first else 0, "start",
                   f"start pose against INIT {init.name} not checked (no joint target to compare)")
        else:
            d = np.abs(np.asarray(target.joints_deg, dtype=float) - prev)
            j = int(np.nanargmax(d)) if np.isfinite(d).any() else 0
            if not np.isfinite(d).all() or d[j] > start_tolerance_deg:
                f.error(first[0], "start",
                        f"first target P[{target.index}] differs from INIT {init.name}'s last "
                        f"pose by {d[j]:.4f} deg on J{j + 1} (tolerance {start_tolerance_deg} deg)")

    # body walk --------------------------------------------------------------------------------
    off_itp: list[int] = []
    unknown_start: list[int] = []
    frame_warned = False
    call_warned = False
    flow_lines: list[int] = []
    for n, item in enumerate(body, 1):
        if isinstance(item, Instruction):
            text = item.text
            if not text.isascii() or "\n" in text or "\r" in text:
                f.error(n, "instruction", f"{text[:40]!r} has a line break or non-ASCII")
            if _MOTION_START.match(text):
                f.warn(n, "motion", f"{text[:60]!r} (register/PR target, register speed, CNT R[] "
                       "or CR/CD) is not checked offline")
                prev = None
            elif _CONTROL_FLOW.match(text.strip()):
                flow_lines.append(n)
            state = _frame_state([item], state)
            continue
        m = item
        allowed = _J_UNITS if m.kind == "J" else _LC_UNITS
        if m.kind not in ("J", "L", "C"):
            f.error(n, "kind", f"motion kind {m.kind!r} (expected J, L or C)")
        elif m.unit not in allowed:
            f.error(n, "speed", f"{m.kind} motion with speed in {m.unit} (expected "
                    f"{', '.join(u for u in UNITS if u in allowed)})")
        speed = float(m.speed)
        if not (math.isfinite(speed) and speed > 0):
            f.error(n, "speed", f"speed {m.speed!r} {m.unit} is not > 0")
        elif m.unit == "%" and not (speed.is_integer() and 1 <= speed <= 100):
            f.error(n, "speed", f"{_plain(speed)}% is not an integer 1..100")
        elif m.unit == "msec" and not (speed.is_integer() and 1 <= speed <= 32000):
            f.error(n, "speed", f"{_plain(speed)}msec is not an integer 1..32000")
        if m.cnt is not None and not (float(m.cnt).is_integer() and 0 <= m.cnt <= 100):
            f.error(n, "termination", f"CNT{m.cnt} is outside 0..100")
        if m.acc is not None:
            if not (float(m.acc).is_integer() and 1 <= m.acc <= 150):
                f.error(n, "ACC", f"ACC{m.acc} is outside 1..150")
            elif m.acc > 100:
                f.warn(n, "ACC", f"ACC{m.acc} above 100 is accepted only by some controllers")
        if m.kind == "C" and m.via is None:
            f.error(n, "via", "circular motion without a via point")
        if m.kind != "C" and m.via is not None:
            f.error(n, "via", f"{m.kind} motion with a via point")

        path: list[NDArray[np.float64]] = []
        complete = True
        for idx, fld in ((m.via, "via"), (m.position, "position")):
            if idx is None:
                continue
            pos = program.positions.get(idx)
            if pos is None:
                f.error(n, fld, f"P[{idx}] is not in /POS")
                complete = False
                continue
            for key, attr, label in (("UFRAME_NUM", "uframe", "UF"), ("UTOOL_NUM", "utool", "UT")):
                active = state[key]
                if active is None:
                    if not frame_warned:
                        f.warn(n, key, f"{key} is not set before this motion; the controller's "
                               "current frame is used")
                        frame_warned = True
                elif active == AFTER_CALL:
                    if not call_warned:
                        f.warn(n, key, "frame unknown after a CALL (the called program may set "
                               "UTOOL_NUM/UFRAME_NUM): UF/UT of the positions not checked until "
                               "they are set again")
                        call_warned = True
                elif getattr(pos, attr) is None:
                    f.warn(n, key, f"P[{idx}] has {label} : F (no frame recorded): the frame "
                           f"in force ({key}={active}) is not compared")
                elif active != "?" and getattr(pos, attr) != active:
                    f.error(n, key, f"P[{idx}] has {label} : {getattr(pos, attr)} in /POS but "
                            f"{key}={active} is in force")
            if isinstance(pos, JointPosition) and all(math.isfinite(x) for x in pos.joints_deg):
                path.append(np.asarray(pos.joints_deg, dtype=float))
            else:
                complete = False

        timed = m.unit in ("sec", "msec") and math.isfinite(speed) and speed > 0
        if timed:
            dt = speed if m.unit == "sec" else speed / 1000.0
            if itp_ms and abs(dt * 1000 / itp_ms - round(dt * 1000 / itp_ms)) > 1e-6:
                off_itp.append(n)
            if prev is None or not complete:
                unknown_start.append(n)
            else:
                steps = np.diff(np.stack([prev, *path]), axis=0)
                travel = np.abs(steps).sum(axis=0)
                rate = travel / dt
                for j in np.flatnonzero(rate > vmax * (1 + 1e-9)):
                    f.error(n, "speed", f"J{j + 1} moves {travel[j]:.3f} deg in {dt:.3f} s = "
                            f"{rate[j]:.1f} deg/s, over its {vmax[j]:.1f} deg/s limit")
                if limits.j3_velocity_on_urdf_too:
                    t3 = np.abs(steps[:, 2] + steps[:, 1]).sum()
                    if t3 / dt > vmax[2] * (1 + 1e-9):
                        f.error(n, "speed", f"URDF θ3 = J3 + J2 moves {t3:.3f} deg in {dt:.3f} s"
                                f" = {t3 / dt:.1f} deg/s, over the J3 limit {vmax[2]:.1f} deg/s "
                                "(applied to both conventions: j3_velocity_on_urdf_too)")
        prev = path[-1] if complete and path else None

    if off_itp:
        f.warn(off_itp[0], "speed", f"{len(off_itp)} segment time(s) not a multiple of the "
               f"{itp_ms:g} ms ITP (first on line {off_itp[0]}); the controller is reported to "
               "round them up")
    if unknown_start:
        f.warn(unknown_start[0], "speed", f"{len(unknown_start)} time-based segment(s) not "
               f"speed-checked: start or target pose unknown (first on line "
               f"{unknown_start[0]}; pass init= to check the first segment)")
    if flow_lines:
        f.warn(flow_lines[0], "control flow", "JMP/IF/CALL present: segments were checked in "
               "program order only")
    problems = tuple(sorted(f.items, key=lambda p: p.line))   # stable: program-level first
    return ValidationReport(ok=not any(p.severity == "error" for p in problems),
                            problems=problems)


_validate_program = validate


def save_ls(program: TPProgram, path: str | Path, *, validate: bool = True,
            created: datetime | None = None, limits: JointLimits | None = None,
            init: TPProgram | None = None,
            tools: Mapping[int, ArrayLike] | None = None) -> Path:
    """Write ``program`` atomically as ASCII .LS (CRLF) and return the path written.

    ``path`` is a file ``<NAME>.LS`` (the file name must match the program name, because the
    controller files programs by it) or a directory. Unless ``validate=False``, the program is
    checked first (``limits``, ``init``, ``tools`` as in :func:`validate`) and a program with
    errors raises :class:`ProgramValidationError` without touching the file.
    """
    path = Path(path)
    if path.is_dir():
        path = path / f"{program.name}.LS"
    if path.suffix.upper() != ".LS":
        raise InputFormatError(f"{path.name!r} is not an .LS file", path=path,
                               expected=f"{program.name}.LS")
    if path.stem.upper() != program.name.upper():
        raise InputFormatError(f"file name {path.name!r} does not match the program name "
                               f"{program.name!r}", path=path, expected=f"{program.name}.LS")
    if validate:
        report = _validate_program(program, limits=limits, init=init, tools=tools)
        if not report.ok:
            raise ProgramValidationError(program.name, report)
    text = write_ls(program, created=created)
    try:
        data = text.encode("ascii")
    except UnicodeEncodeError as exc:
        line = text[:exc.start].count("\n") + 1
        raise InputFormatError(f"non-ASCII character {text[exc.start]!r}", path=path,
                               line=line, expected="ASCII text for the controller") from None
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    return path
