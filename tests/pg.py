"""A throw-away PostgreSQL 15 server for the tests (the several-machine tuning storage).

:func:`postgres_server` runs ``initdb`` and ``pg_ctl`` from :data:`PG_BIN` on a temporary
directory, listening on 127.0.0.1 only, on a free port, and stops and removes it
afterwards.  PostgreSQL refuses to run as root, so when the tests run as root (CI, this
machine image) the server runs as the unprivileged ``postgres`` user of the image
(``runuser -u postgres --``).  Authentication is ``trust`` for connections from this
machine: the server lives for one test session and holds nothing else.

The server binaries come from the Debian package ``postgresql-15`` (``.ci/run`` installs
it where it is missing); the driver from ``pip install "pavedesign[postgres]"`` (psycopg),
which the test extra includes.  Neither is optional: a missing one fails the tests that
need it, naming the install command, instead of skipping them.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

#: Where Debian's postgresql-15 package puts the server binaries.
PG_BIN = Path("/usr/lib/postgresql/15/bin")
#: The unprivileged user the server runs as when the tests run as root.
PG_USER = "postgres"


@dataclass(frozen=True)
class PostgresServer:
    """A running server: ``host``, ``port``, the superuser ``user`` and its data ``root``."""

    host: str
    port: int
    user: str
    root: Path

    def url(self, database: str, driver: str = "psycopg") -> str:
        """SQLAlchemy URL of ``database`` on this server (``postgresql+psycopg://...``)."""
        return f"postgresql+{driver}://{self.user}@{self.host}:{self.port}/{database}"

    def createdb(self, database: str) -> str:
        """Create ``database`` with PostgreSQL's own ``createdb``; return its URL."""
        subprocess.run(
            [str(PG_BIN / "createdb"), "-h", self.host, "-p", str(self.port), "-U", self.user,
             database],
            check=True, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        return self.url(database)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _as_server_user(cmd: list[str]) -> list[str]:
    if os.geteuid() != 0:
        return cmd
    return ["runuser", "-u", PG_USER, "--", *cmd]


def missing_pieces() -> list[str]:
    """What this machine lacks to run the server and reach it (empty: nothing)."""
    missing = []
    if not (PG_BIN / "initdb").is_file():
        missing.append(
            f"{PG_BIN / 'initdb'} is missing: apt-get update && apt-get install postgresql-15"
        )
    if os.geteuid() == 0:
        try:
            import pwd

            pwd.getpwnam(PG_USER)
        except KeyError:
            missing.append(f"no user {PG_USER!r} to run the server as (it refuses root)")
    try:
        import psycopg  # noqa: F401
    except ImportError:
        missing.append('the driver is missing: pip install "pavedesign[postgres]"')
    return missing


@contextmanager
def postgres_server() -> Iterator[PostgresServer]:
    """Start a throw-away server; stop it and remove its directory on exit."""
    missing = missing_pieces()
    if missing:
        raise RuntimeError("cannot start the test PostgreSQL server: " + "; ".join(missing))
    root = Path(tempfile.mkdtemp(prefix="pavedesign-pg-"))
    data, log = root / "data", root / "server.log"
    if os.geteuid() == 0:
        shutil.chown(root, user=PG_USER)
    port = _free_port()
    run = {"check": True, "capture_output": True, "text": True, "timeout": 120}
    started = False
    try:
        subprocess.run(
            _as_server_user([str(PG_BIN / "initdb"), "-D", str(data), "-U", PG_USER,
                             "--auth=trust", "--encoding=UTF8", "--no-sync"]),
            **run,
        )  # fmt: skip
        options = f"-c listen_addresses=127.0.0.1 -p {port} -c unix_socket_directories={root}"
        subprocess.run(
            _as_server_user([str(PG_BIN / "pg_ctl"), "-D", str(data), "-l", str(log), "-o",
                             options, "-w", "-t", "60", "start"]),
            **run,
        )  # fmt: skip
        started = True
        yield PostgresServer("127.0.0.1", port, PG_USER, root)
    except subprocess.CalledProcessError as e:
        text = log.read_text(encoding="utf-8", errors="replace") if log.exists() else ""
        raise RuntimeError(
            f"{e.cmd} failed ({e.returncode}): {e.stderr.strip()} {text[-2000:]}"
        ) from e
    finally:
        if started:
            subprocess.run(
                _as_server_user([str(PG_BIN / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w",
                                 "stop"]),
                capture_output=True, timeout=120,
            )  # fmt: skip
        shutil.rmtree(root, ignore_errors=True)
