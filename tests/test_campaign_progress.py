"""``pinftc campaign`` progress: "a progress bar (runs done / failed / ETA) on a terminal,
plain lines otherwise", checked on a real pseudo-terminal (``pty``) and on a pipe.

The CLI runs in a subprocess, one worker, one run per task and one task in flight, so the
runs go in file order: 8 on a good arm, then 8 on an arm whose URDF is broken once the
coordinator has resolved the campaign (the process group is stopped while it is broken,
before the worker reaches that arm): those 8 fail in the worker, as runs do. Each drawn
count is then known exactly: after ``n`` runs, ``max(0, n - 8)`` failed.
"""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import shutil
import signal
import sqlite3
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TWO_LINK = REPO / "urdf" / "two_link.urdf"
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
ENV.pop("COLUMNS", None)
ENV.pop("LINES", None)

CAMPAIGN = """\
name = "progress"
duration = 0.6
step = 1e-3
controllers = ["aftsmc", "ctc"]
[base]
robot = {{ urdf = "{good}" }}
initial = {{ q = [0.05, 0.0] }}
reference = {{ kind = "sinusoid", amplitude = [0.1, 0.1], frequency = [2.0, 3.0] }}
[base.controllers.aftsmc]
preset = "paper"
[axes]
"robot" = ["{good}", "{doomed}"]
"fault.kappa" = [0.1, 0.5]
"fault.onset" = [0.1, 0.3]
[criteria]
band = 0.05
hold = 0.2
"""
RUNS, GOOD = 16, 8
BROKEN = "<robot name='broken'><link name="
FAILURE_LINE = re.compile(  # the worker's multi-line message on one line (a bar clears with \r)
    rb"(?:^|\r)pinftc campaign: run [0-9a-f]{16} failed: ScenarioError: 1 problem\(s\): - "
    rb"robot: cannot parse URDF '[^'\r\n]+doomed.urdf': [^\r\n]+\r?$",
    re.MULTILINE,
)


def _setup(tmp_path: Path) -> tuple[Path, Path]:
    good, doomed = tmp_path / "good.urdf", tmp_path / "doomed.urdf"
    shutil.copy(TWO_LINK, good)
    shutil.copy(TWO_LINK, doomed)
    f = tmp_path / "progress.toml"
    f.write_text(CAMPAIGN.format(good=good, doomed=doomed))
    return f, doomed


def _argv(f: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "pinftc.cli", "campaign", str(f), "--out", str(out),
            "--workers", "1", "--max-in-flight", "1", "--group-size", "1",
            "--no-report"]  # fmt: skip


def _rows(db: Path) -> int:
    with sqlite3.connect(db, timeout=10) as con:
        try:
            return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        except sqlite3.OperationalError:
            return 0


def _drive(proc: subprocess.Popen, fd: int, db: Path, doomed: Path | None) -> bytes:
    """All the output read from ``fd``; once the campaign is resolved (its first line),
    ``doomed`` is broken while the process group is stopped before any run on it."""
    out = b""
    deadline = time.monotonic() + 90
    quiet_since: float | None = None
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([fd], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(fd, 65536)
                except OSError:  # a pty whose slave side is closed everywhere
                    chunk = b""
                if not chunk:
                    break
                out += chunk
            elif proc.poll() is not None:  # exited; a leftover child may hold the fd
                quiet_since = quiet_since or time.monotonic()
                if time.monotonic() - quiet_since > 3:
                    break
            if doomed is not None and b" already in " in out:
                os.killpg(proc.pid, signal.SIGSTOP)
                try:
                    # one task in flight, in order: the worker is at most on run rows + 1
                    assert db.is_file() is False or _rows(db) < GOOD, "too late to break it"
                    doomed.write_text(BROKEN)
                finally:
                    os.killpg(proc.pid, signal.SIGCONT)
                doomed = None
        else:
            raise AssertionError(f"no end of output in 90 s: {out!r}")
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return out


def _on_pty(argv: list[str], db: Path, doomed: Path | None, size: tuple[int, int] | None):
    """Run ``argv`` with stdin/stdout/stderr on a new pty (``size``: rows, columns)."""
    master, slave = pty.openpty()
    if size is not None:
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", *size, 0, 0))
    try:
        proc = subprocess.Popen(
            argv, env=ENV, stdin=slave, stdout=slave, stderr=slave, start_new_session=True
        )
        os.close(slave)
        slave = -1
        out = _drive(proc, master, db, doomed)
    finally:
        if slave >= 0:
            os.close(slave)
        os.close(master)
    return proc.returncode, out


BAR = re.compile(
    rb"\r *(\d+)%\|[^|\r\n]*\| (\d+)/(\d+) \[(\d\d:\d\d)<(\d\d:\d\d|\?), [^,\]]+, failed=(\d+)\]"
)


def _frames(out: bytes) -> list[tuple[int, int, int, bytes, int]]:
    """Every drawn bar: (percent, done, total, remaining, failed)."""
    return [(int(p), int(n), int(t), rem, int(f)) for p, n, t, _, rem, f in BAR.findall(out)]


def test_a_tqdm_bar_with_done_failed_and_eta_on_a_terminal(tmp_path: Path) -> None:
    f, doomed = _setup(tmp_path)
    out = tmp_path / "out"
    db = out / "campaign.sqlite"
    code, text = _on_pty(_argv(f, out), db, doomed, (24, 100))
    assert code == 0, text
    frames = _frames(text)
    assert len(frames) >= 3, text  # the first (0 done), some in between, the last
    assert frames[0][:2] == (0, 0) and frames[0][3] == b"?"
    assert frames[-1][:3] == (100, RUNS, RUNS) and frames[-1][4] == RUNS - GOOD
    for _, done, total, _, failed in frames:  # each drawn count is the current one
        assert total == RUNS and failed == max(0, done - GOOD), frames
    assert any(0 < n < RUNS and re.fullmatch(rb"\d\d:\d\d", r) for _, n, _, r, _ in frames)
    for frame in BAR.finditer(text):  # the bar fits the terminal's 100 columns
        assert len(frame[0].decode().lstrip("\r")) <= 100, frame
    assert len(FAILURE_LINE.findall(text)) == RUNS - GOOD  # each failure on its own line
    assert b"16 runs recorded (8 error," in text and b"Traceback" not in text

    # resumed on a terminal that reports no size: still a bar (80 columns), and it counts
    # the runs already stored, their failures included
    doomed.write_text(TWO_LINK.read_text())
    f.write_text(f.read_text().replace("[0.1, 0.5]", "[0.1, 0.5, 0.9]"))
    code, text = _on_pty(_argv(f, out), db, None, None)
    assert code == 0, text
    frames = _frames(text)
    assert frames and frames[0][1:3] == (RUNS, 24) and frames[-1][1:3] == (24, 24), text
    assert {fr[4] for fr in frames} == {RUNS - GOOD}
    assert all(len(frame[0].decode().lstrip("\r")) <= 80 for frame in BAR.finditer(text))
    assert b"24 runs recorded (8 error," in text


def test_plain_lines_on_a_pipe(tmp_path: Path) -> None:
    f, doomed = _setup(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _argv(f, out), env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        start_new_session=True,
    )  # fmt: skip
    assert proc.stderr is not None and proc.stdout is not None
    err = _drive(proc, proc.stderr.fileno(), out / "campaign.sqlite", doomed)
    stdout = proc.stdout.read()
    proc.stdout.close()
    proc.stderr.close()
    assert proc.returncode == 0, err
    for stream in (err, stdout):
        assert b"\r" not in stream and b"\x1b" not in stream  # no bar, no ANSI codes
    lines = err.decode().splitlines()
    progress = [
        re.fullmatch(r"pinftc campaign: (\d+)/16 runs done, (\d+) failed, ETA (\d+) s", line)
        for line in lines
    ]
    counts = [(int(m[1]), int(m[2]), int(m[3])) for m in progress if m]
    assert counts[0][0] == 1 and counts[-1] == (RUNS, RUNS - GOOD, 0), lines
    assert all(failed == max(0, done - GOOD) for done, failed, _ in counts), lines
    assert len(FAILURE_LINE.findall(err)) == RUNS - GOOD
    others = [line for line, m in zip(lines, progress, strict=True) if not m]
    assert len(others) == 1 + RUNS - GOOD and "16 runs, 0 already in" in others[0], lines
    assert stdout.decode().startswith("16 runs recorded (8 error,")
