"""Where the controller is and how the driver talks to it (frozen, each default stated once).

Address and credentials come from here or from the environment (``HUMREP_FANUC_HOST``,
``HUMREP_FANUC_FTP_PORT``, ``HUMREP_FANUC_COMMAND_PORT``, ``HUMREP_FANUC_STREAM_PORT``,
``HUMREP_FANUC_ABORT_PORT``, ``HUMREP_FANUC_FTP_USER``, ``HUMREP_FANUC_FTP_PASSWORD``); the
credentials are never written into session files or logs: :meth:`FanucSettings.record` is what
outputs may store.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields, replace
from typing import Any

from humrep_lab.errors import InputFormatError
from instruments.fanuc.protocol import HEARTBEAT_S, LINK_TIMEOUT_S


@dataclass(frozen=True)
class FanucSettings:
    """Controller address, ports (FTP and the three HRMP server tags), timeouts (s)."""

    host: str = "127.0.0.1"
    ftp_port: int = 21                 # the controller's built-in FTP server
    command_port: int = 59002          # HRMP command server (tag S3:, see karel/README.md)
    stream_port: int = 59003           # HRMP joint stream (tag S4:)
    abort_port: int = 59004            # HRMP abort server (tag S5:)
    device: str = "MD:"                # where programs are loaded (needs the ASCII loader)
    ftp_user: str = field(default="anonymous", repr=False)
    ftp_password: str = field(default="", repr=False)
    connect_timeout_s: float = 3.0
    call_timeout_s: float = 5.0        # every HRMP request
    ftp_timeout_s: float = 10.0        # every FTP command/transfer
    abort_timeout_s: float = 2.0       # one ABORT attempt (two are made)
    heartbeat_s: float = HEARTBEAT_S   # HRMP heartbeat period
    link_timeout_s: float = LINK_TIMEOUT_S   # a peer silent this long is gone

    def with_env(self, env: dict[str, str] | None = None) -> FanucSettings:
        """These settings with ``HUMREP_FANUC_*`` environment variables applied."""
        env = dict(os.environ if env is None else env)
        changes: dict[str, Any] = {}
        for name in ("host", "ftp_user", "ftp_password", "ftp_port", "command_port",
                     "stream_port", "abort_port"):
            value = env.get(f"HUMREP_FANUC_{name.upper()}")
            if not value:
                continue
            if name.endswith("_port"):
                if not value.isdigit() or not 0 < int(value) < 65536:
                    raise InputFormatError(f"{value!r} is not a port number",
                                           field=f"HUMREP_FANUC_{name.upper()}",
                                           expected="1..65535")
                changes[name] = int(value)
            else:
                changes[name] = value
        return replace(self, **changes)

    def record(self) -> dict[str, Any]:
        """The settings an output may record: everything but the credentials."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in ("ftp_user", "ftp_password")}


SIM_LAB = FanucSettings(ftp_port=50021)
"""The simulated lab's controller (``humrep sim lab``, ``--sim``): loopback, FTP on 50021
(21 needs root), the HRMP ports as on the robot."""

__all__ = ["SIM_LAB", "FanucSettings"]
