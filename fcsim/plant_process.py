"""Start the plant (``sitl-plant``) as a child process and stop it by its PID."""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass


@dataclass
class PlantProcess:
    proc: subprocess.Popen
    address: tuple[str, int]

    @classmethod
    def start(cls, model: str = "rigid_body", frame: str = "plus", airframe: str | None = None,
              extra: tuple[str, ...] = (), timeout_s: float = 15.0) -> "PlantProcess":
        args = [sys.executable, "-m", "sitl.server", "--bind", "127.0.0.1:0", "--model", model,
                "--frame", frame, *extra]
        if airframe:
            args += ["--airframe", airframe]
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        line = proc.stdout.readline() if proc.stdout else ""
        prefix = "sitl-plant listening on "
        if not line.startswith(prefix):
            proc.kill()
            proc.wait()
            raise RuntimeError(f"plant process did not start (said {line!r})")
        host, _, port = line[len(prefix):].strip().rpartition(":")
        return cls(proc, (host, int(port)))

    @property
    def pid(self) -> int:
        return self.proc.pid

    def stop(self, timeout_s: float = 3.0) -> int:
        """Wait for the plant to exit (after BYE), terminate it, kill it if it still lives."""
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            try:
                return self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                return self.proc.wait()
