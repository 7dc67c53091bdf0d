"""The log folder as ArduPilot keeps it (AP_Logger_File): numbered files 00000001.BIN,
00000002.BIN, ... and LASTLOG.TXT with the number of the newest; at most LOG_MAX_FILES
logs (the oldest go first). Writing is off the control loop: ``LogFile.write`` only
appends bytes to a list, a thread hands them to the OS every FLUSH_S, so a SIGKILL loses at
most that much and leaves whole messages (each batch is one ``os.write`` of whole
messages); ``close`` writes the rest and fsyncs.
"""
from __future__ import annotations

import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path

from dataflash.format import header_messages

FLUSH_S = 0.25
_NAME = re.compile(r"^(\d{8})\.BIN$", re.IGNORECASE)


@dataclass(frozen=True)
class LogInfo:
    number: int
    path: Path
    size: int
    mtime_s: float


def list_logs(folder: str | Path) -> list[LogInfo]:
    """The logs in ``folder``, oldest number first (none if it does not exist)."""
    folder = Path(folder)
    out = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return []
    for e in entries:
        m = _NAME.match(e.name)
        if m and e.is_file():
            st = e.stat()
            out.append(LogInfo(int(m.group(1)), Path(e.path), st.st_size, st.st_mtime))
    return sorted(out, key=lambda i: i.number)


def next_number(folder: Path) -> int:
    """LASTLOG.TXT + 1 (or the highest file's + 1), as AP_Logger_File numbers logs."""
    last = 0
    try:
        last = int((folder / "LASTLOG.TXT").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        pass
    logs = list_logs(folder)
    if logs:
        last = max(last, logs[-1].number)
    return last + 1


def erase_all(folder: str | Path, keep: Path | None = None) -> int:
    """Delete every log (LOG_ERASE) but ``keep`` (the one being written); the count."""
    n = 0
    for info in list_logs(folder):
        if keep is not None and info.path == keep:
            continue
        try:
            info.path.unlink()
            n += 1
        except OSError:
            pass
    return n


class LogFile:
    """One log being written: ``write`` from the control loop, the OS writes in a thread."""

    def __init__(self, folder: str | Path, max_files: int = 500, time_us: int = 0) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.number = next_number(self.folder)
        self.path = self.folder / f"{self.number:08d}.BIN"
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        (self.folder / "LASTLOG.TXT").write_text(f"{self.number}\r\n")
        self._prune(max_files)
        self._pending: list[bytes] = [header_messages(time_us)]
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.bytes_written = 0
        self._thread = threading.Thread(target=self._run, daemon=True,
                                        name=f"dataflash-{self.number}")
        self._thread.start()

    def _prune(self, max_files: int) -> None:
        logs = [i for i in list_logs(self.folder) if i.path != self.path]
        for info in logs[:max(0, len(logs) - max(max_files - 1, 0))]:
            try:
                info.path.unlink()
            except OSError:
                pass

    def write(self, data: bytes) -> None:
        """Queue whole messages (the control loop's only cost: a list append)."""
        self._pending.append(data)

    def _drain(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, []
            if pending and self._fd >= 0:
                data = b"".join(pending)
                view = memoryview(data)
                while view:
                    n = os.write(self._fd, view)
                    view = view[n:]
                self.bytes_written += len(data)

    def _run(self) -> None:
        while not self._stop.wait(FLUSH_S):
            self._drain()

    def close(self) -> None:
        """Write what is queued, fsync and close (idempotent)."""
        self._stop.set()
        self._thread.join(5.0)
        self._drain()
        with self._lock:
            if self._fd >= 0:
                try:
                    os.fsync(self._fd)
                finally:
                    os.close(self._fd)
                    self._fd = -1
