"""Program upload over the controller's FTP server (``ftplib``), with read-back verification.

ASCII ``STOR NAME.LS`` into ``MD:``: with the ASCII Program Loader option (R796; R507 "ASCII
Upload" on older controllers) the controller translates the .LS into program ``NAME`` on arrival.
Fallbacks without it (not implemented here, see ``karel/README.md``): upload to ``UD1:``/``FR:``
and have KAREL run ``KCL('COPY ud1:\\NAME.LS TO md:\\NAME.LS')``, or upload a binary ``.TP`` made
by Roboguide's ``MakeTP`` (``TYPE I``).

The controller reports refusals only in the FTP reply: "in use" (selected, running or paused),
"write protected", load (translation) errors, a full device. :func:`refusal_error` maps the
reply text to our error types by those words, keeping the controller's text in the message.
After the upload the program is read back (``RETR NAME.LS``, which the controller re-exports
from the loaded program) and its /MN and /POS compared with what was sent.
"""

from __future__ import annotations

import ftplib
import io
from dataclasses import dataclass

from humrep_lab.errors import HumrepError
from instruments.fanuc.errors import (
    ControllerConnectionError,
    ControllerError,
    ControllerLoginError,
    ControllerTimeoutError,
    DeviceFullError,
    ProgramInUseError,
    ProgramLoadError,
    ReadbackMismatchError,
    WriteProtectedError,
)
from instruments.fanuc.ls import parse_ls
from instruments.fanuc.settings import FanucSettings
from instruments.fanuc.tp import TPProgram

CHECKLIST = ("check: controller powered and booted, Ethernet cable, the host address and port, "
             "FTP enabled under SETUP > Host Comm > FTP")


@dataclass(frozen=True)
class Sent:
    """One program to upload: its name, the .LS bytes (CRLF) and the parsed program."""

    name: str
    data: bytes
    program: TPProgram


def refusal_error(reply: str, action: str) -> ControllerError:
    """Our error for an FTP error reply (``action`` says what was attempted)."""
    text = reply.strip()
    low = text.lower()
    msg = f"{action}: the controller answered {text!r}"
    if "in use" in low or "selected" in low or "running" in low:
        return ProgramInUseError(msg + " (the program is selected, running or paused; abort "
                                 "or deselect it, or upload under another name)", text=text)
    if "protect" in low:
        return WriteProtectedError(msg + " (remove the write protection on the pendant: "
                                   "SELECT > DETAIL > Write protect OFF)", text=text)
    if "full" in low or "space" in low or text.startswith("552"):
        return DeviceFullError(msg + " (delete unused programs from MD:)", text=text)
    if "load" in low or "option" in low or "translat" in low:
        return ProgramLoadError(msg + " (the .LS was not turned into a program: check it with "
                                "`humrep program check`, and that the ASCII Program Loader "
                                "option is installed)", text=text)
    return ControllerError(msg, text=text)


def connect(s: FanucSettings) -> ftplib.FTP:
    """A logged-in FTP session in ``s.device`` (raises our errors, never ftplib's)."""
    where = f"FTP {s.host}:{s.ftp_port}"
    ftp = ftplib.FTP(timeout=s.ftp_timeout_s)
    try:
        ftp.connect(s.host, s.ftp_port, timeout=s.connect_timeout_s)
    except (OSError, EOFError, ftplib.Error) as exc:
        ftp.close()
        raise ControllerConnectionError(f"{where}: cannot connect ({exc}); {CHECKLIST}") from None
    ftp.sock.settimeout(s.ftp_timeout_s)
    try:
        ftp.login(s.ftp_user, s.ftp_password)
    except ftplib.error_perm as exc:
        ftp.close()
        raise ControllerLoginError(f"{where}: login refused ({str(exc).strip()}); check the "
                                   "FTP user and password (HUMREP_FANUC_FTP_USER/_PASSWORD) "
                                   "and the controller's FTP access level", text=str(exc)) from None
    except (OSError, EOFError, ftplib.Error) as exc:
        ftp.close()
        raise ControllerConnectionError(f"{where}: login failed ({exc})") from None
    try:
        ftp.cwd(s.device)
    except ftplib.Error as exc:
        ftp.close()
        raise ControllerError(f"{where}: no device {s.device} ({str(exc).strip()})",
                              text=str(exc)) from None
    return ftp


def _call(action: str, fn, *args):
    try:
        return fn(*args)
    except ftplib.error_perm as exc:
        raise refusal_error(str(exc), action) from None
    except ftplib.error_temp as exc:
        raise refusal_error(str(exc), action) from None
    except TimeoutError as exc:
        raise ControllerTimeoutError(f"{action}: no answer from the FTP server ({exc})") from None
    except (OSError, EOFError, ftplib.Error) as exc:
        raise ControllerConnectionError(f"{action}: the FTP connection broke ({exc!r})") from None


def store(ftp: ftplib.FTP, p: Sent) -> None:
    """ASCII ``STOR NAME.LS`` (``storlines`` sends CRLF line ends, as the controller wants)."""
    _call(f"upload of {p.name}.LS", ftp.storlines, f"STOR {p.name}.LS", io.BytesIO(p.data))


def read_back(ftp: ftplib.FTP, name: str) -> str:
    """The controller's export of program ``name`` as .LS text (CRLF)."""
    lines: list[str] = []
    _call(f"read-back of {name}.LS", ftp.retrlines, f"RETR {name}.LS", lines.append)
    return "\r\n".join(lines) + "\r\n"


def programs(ftp: ftplib.FTP) -> list[str]:
    """Names of the TP programs on the device (``NAME.TP`` in its listing)."""
    names = _call("listing of the program device", ftp.nlst)
    return sorted({n.rsplit("/", 1)[-1][:-3].upper() for n in names if n.upper().endswith(".TP")})


def delete(ftp: ftplib.FTP, name: str) -> None:
    _call(f"delete of {name}", ftp.delete, f"{name}.TP")


def compare(sent: Sent, text: str) -> None:
    """Raise :class:`ReadbackMismatchError` unless the read-back's /MN and /POS equal ``sent``'s."""
    try:
        back = parse_ls(text, f"{sent.name}.LS (read back)")
    except HumrepError as exc:
        raise ReadbackMismatchError(f"{sent.name}: the program read back does not parse ({exc})"
                                    ) from None
    a, b = sent.program, back
    if a.name != b.name:
        raise ReadbackMismatchError(f"{sent.name}: read back as program {b.name}")
    for k, (x, y) in enumerate(zip(a.body, b.body, strict=False), start=1):
        if x != y:
            raise ReadbackMismatchError(f"{sent.name}: /MN line {k} differs on the controller: "
                                        f"sent {x}, read back {y}")
    if len(a.body) != len(b.body):
        raise ReadbackMismatchError(f"{sent.name}: /MN has {len(b.body)} lines on the "
                                    f"controller, {len(a.body)} were sent")
    for idx in sorted(set(a.positions) | set(b.positions)):
        if a.positions.get(idx) != b.positions.get(idx):
            raise ReadbackMismatchError(f"{sent.name}: P[{idx}] differs on the controller: sent "
                                        f"{a.positions.get(idx)}, read back "
                                        f"{b.positions.get(idx)}")


def upload(s: FanucSettings, items: list[Sent]) -> list[int]:
    """Upload ``items`` in order, each read back and compared; the byte counts sent.

    All or nothing: when any step fails, every program this call stored is deleted again
    (best effort, on a fresh connection if the first broke) and the error says what the device
    holds afterwards — asked, not assumed.
    """
    stored: list[str] = []
    ftp = None
    try:
        ftp = connect(s)
        for p in items:
            stored.append(p.name)
            store(ftp, p)
            compare(p, read_back(ftp, p.name))
        return [len(p.data) for p in items]
    except ControllerError as exc:
        after = _clean_up(s, ftp, stored, exc)
        raise type(exc)(f"{exc}; {after}", code=exc.code, text=exc.text) from None
    finally:
        if ftp is not None:
            try:
                ftp.quit()
            except (OSError, EOFError, ftplib.Error):
                ftp.close()


def _clean_up(s: FanucSettings, ftp: ftplib.FTP | None, names: list[str],
              exc: ControllerError) -> str:
    """Delete ``names`` if present; describe the device state afterwards."""
    if not names or isinstance(exc, ProgramInUseError | WriteProtectedError):
        return "nothing was replaced"
    last: ControllerError = exc
    for attempt in range(2):
        own = None
        try:
            if ftp is None or attempt:
                ftp = own = connect(s)
            present = set(programs(ftp))
            removed = []
            for n in names:
                if n in present:
                    delete(ftp, n)
                    removed.append(n)
            left = set(names) & set(programs(ftp))
            if left:
                return f"the controller still holds {', '.join(sorted(left))}"
            if removed:
                return (f"removed {', '.join(removed)} again: the controller holds none of "
                        f"{', '.join(names)}")
            return f"the controller holds none of {', '.join(names)}"
        except ControllerError as again:
            last = again
        finally:
            if own is not None:
                own.close()
    return f"the state of {', '.join(names)} on the controller is unknown ({last})"


__all__ = ["CHECKLIST", "Sent", "compare", "connect", "delete", "programs", "read_back",
           "refusal_error", "store", "upload"]
