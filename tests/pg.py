"""A real PostgreSQL server for the tests: Debian's ``postgresql`` package, started in a
temporary folder (``initdb``, ``pg_ctl``) on a free port of 127.0.0.1 and stopped again.

As root (the CI's case) the server runs as the ``postgres`` user the package makes (or
``nobody``): PostgreSQL refuses to run as root. Trust authentication on 127.0.0.1 only,
fsync off (a test server, thrown away). :func:`pg_binaries` is None where the package
is missing; the fixtures then skip PostgreSQL, saying so (``make test`` installs it).
"""

from __future__ import annotations

import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import psycopg

SUPERUSER = "stripescan"
MISSING = ("PostgreSQL's server binaries (initdb, pg_ctl) are not installed: "
           "apt-get install postgresql (make test does)")


def pg_binaries() -> Path | None:
    """The newest ``/usr/lib/postgresql/<version>/bin`` with initdb and pg_ctl."""
    found = [p for p in Path("/usr/lib/postgresql").glob("*/bin")
             if (p / "initdb").is_file() and (p / "pg_ctl").is_file()]
    found.sort(key=lambda p: int(p.parent.name) if p.parent.name.isdigit() else 0)
    return found[-1] if found else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _server_user() -> pwd.struct_passwd | None:
    """Whom the server runs as: None (this user) unless this is root."""
    if os.geteuid() != 0:
        return None
    for name in ("postgres", "nobody"):
        try:
            return pwd.getpwnam(name)
        except KeyError:
            continue
    raise RuntimeError("running as root, and neither a postgres nor a nobody user exists")


@dataclass
class PgServer:
    """One running server: its folder, port and binaries."""

    bin_dir: Path
    folder: Path
    port: int
    user: pwd.struct_passwd | None

    @property
    def data(self) -> Path:
        return self.folder / "data"

    def _run(self, *args: str | Path, timeout: float = 60) -> str:
        command = [str(a) for a in args]
        if self.user is not None:
            command = ["runuser", "-u", self.user.pw_name, "--", *command]
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                              cwd=self.folder)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)}: {done.stdout}\n{done.stderr}")
        return done.stdout

    def url(self, database: str = "postgres") -> str:
        """The SQLAlchemy URL of a database on this server."""
        return f"postgresql+psycopg://{SUPERUSER}@127.0.0.1:{self.port}/{database}"

    def dsn(self, database: str = "postgres") -> str:
        return f"host=127.0.0.1 port={self.port} user={SUPERUSER} dbname={database}"

    def start(self) -> None:
        """Start the server (again, after :meth:`stop`) and wait until it answers."""
        options = (f"-p {self.port} -k {self.folder} -c listen_addresses=127.0.0.1 "
                   "-c fsync=off -c synchronous_commit=off -c full_page_writes=off")
        self._run(self.bin_dir / "pg_ctl", "-D", self.data, "-l", self.folder / "server.log",
                  "-o", options, "-w", "-t", "60", "start", timeout=90)

    def stop(self) -> None:
        """Stop the server (fast: open connections are cut, as when a server goes away)."""
        self._run(self.bin_dir / "pg_ctl", "-D", self.data, "-m", "fast", "-w", "-t", "60",
                  "stop", timeout=90)

    def create_database(self) -> str:
        """A new empty database; its name."""
        name = f"t_{uuid.uuid4().hex[:16]}"
        with psycopg.connect(self.dsn(), autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
        return name

    def drop_database(self, name: str) -> None:
        with psycopg.connect(self.dsn(), autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@contextmanager
def pg_server(bin_dir: Path) -> Iterator[PgServer]:
    """A new cluster in a temporary folder, started; stopped and removed afterwards."""
    user = _server_user()
    folder = Path(tempfile.mkdtemp(prefix="stripescan-pg-"))
    try:
        if user is not None:
            os.chown(folder, user.pw_uid, user.pw_gid)
        server = PgServer(bin_dir=bin_dir, folder=folder, port=_free_port(), user=user)
        server._run(bin_dir / "initdb", "-D", server.data, "-U", SUPERUSER, "-A", "trust",
                    "-E", "UTF8", "--locale=C", "--no-sync", timeout=120)
        server.start()
        try:
            yield server
        finally:
            if (server.data / "postmaster.pid").exists():
                server.stop()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
