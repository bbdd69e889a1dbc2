"""Issue 14, items 3, 6, 7, 8 (folders): one folder writer (smartbeam.fileio) for codegen, the study and
robustness: the manifest rule, one swap so that a kill -9 leaves the old set or the new one whole, an advisory
lock, and stale temporaries of dead processes swept."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from smartbeam import folders as fileio  # the folder writer (smartbeam.folders)
from smartbeam.codegen import command as codegen

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "firmware" / "generated"
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "python"), "OPENBLAS_NUM_THREADS": "1"}


def _sets():
    """Two whole header sets with the same file names: the committed one and one with every file changed."""
    old = {f.name: f.read_text(encoding="utf-8") for f in sorted(COMMITTED.glob("*.h"))}
    new = {n: t.replace("GENERATED FILE, DO NOT EDIT.", "GENERATED FILE, DO NOT EDIT. (second set)", 1)
           for n, t in old.items()}
    assert all(old[n] != new[n] for n in old)
    return old, new


def _contents(d: Path) -> dict:
    return {p.name: p.read_text(encoding="utf-8") for p in d.iterdir() if p.name != fileio.LOCK_FILE}


# A child that writes ``files`` into ``out`` through codegen.write and is killed with SIGKILL at its n-th fsync
# (n >= 1; the old writer fsynced each header as it replaced it), just before (n = -1) or just after (n = -2)
# the swap, or never (n = 0); with a delay, each fsync sleeps (two writers then overlap).
_CHILD = textwrap.dedent("""
    import json, os, signal, sys, time
    from types import SimpleNamespace
    from smartbeam import folders as fileio  # the folder writer (smartbeam.folders)
    from smartbeam.codegen import command as codegen
    out, n, files, delay = sys.argv[1], int(sys.argv[2]), json.load(open(sys.argv[3])), float(sys.argv[4])
    count = [0]
    real_fsync, real_exchange = os.fsync, getattr(fileio, "_exchange", None)
    def fsync(fd):
        count[0] += 1
        if count[0] == n:
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(delay)
        real_fsync(fd)
    os.fsync = fsync
    def exchange(a, b):
        if n == -1:
            os.kill(os.getpid(), signal.SIGKILL)
        r = real_exchange(a, b)
        if n == -2:
            os.kill(os.getpid(), signal.SIGKILL)
        return r
    if real_exchange is not None:
        fileio._exchange = exchange
    try:
        codegen.write(SimpleNamespace(files=files), out)
    except fileio.FolderBusyError as exc:
        print(exc, file=sys.stderr)
        sys.exit(9)
""")


def _child(tmp_path, out, n, files, delay=0.0, wait=True):
    spec = tmp_path / f"files-{abs(hash(json.dumps(files, sort_keys=True)))}.json"
    spec.write_text(json.dumps(files))
    script = tmp_path / "child.py"
    script.write_text(_CHILD)
    cmd = [sys.executable, str(script), str(out), str(n), str(spec), str(delay)]
    if not wait:
        return subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=120)


def test_kill_9_at_any_instant_of_codegen_leaves_the_old_set_or_the_new_one_whole(tmp_path):
    # Issue 14 item 6: the old writer replaced header by header, so a kill between two left a new member beside
    # the old set header (the set no longer built). Every fsync of the write, and both sides of the swap.
    old, new = _sets()
    out = tmp_path / "gen"
    for n in [-1, -2, *range(1, len(old) + 2)]:
        codegen.write(type("G", (), {"files": old}), out)
        assert _contents(out) == old
        r = _child(tmp_path, out, n, new)
        assert r.returncode in (-9, 0), (n, r.stderr)
        got = _contents(out)
        assert got in (old, new), f"kill at step {n}: a mixed set " + str(
            sorted(k for k in got if got[k] != old.get(k)))
        if n == -2:
            assert got == new  # killed after the swap: the new set is in place
    # The killed writers left their temporaries beside the folder; the next writer sweeps them (their pids are
    # gone) and nothing else is left beside the folder.
    codegen.write(type("G", (), {"files": old}), out)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_second_writer_is_refused_while_the_lock_is_held(tmp_path):
    # Issue 14 item 7: no lock: two writers at once broke the set. Now the second is refused, naming the holder.
    old, new = _sets()
    out = tmp_path / "gen"
    codegen.write(type("G", (), {"files": old}), out)
    with fileio.folder_lock(out):
        r = _child(tmp_path, out, 0, new)
        assert r.returncode == 9, r.stderr
        assert f"pid {os.getpid()}" in r.stderr and "is writing this folder" in r.stderr
        assert _contents(out) == old
    assert not (out / fileio.LOCK_FILE).exists()  # released: the folder is as it was
    r = _child(tmp_path, out, 0, new)
    assert r.returncode == 0, r.stderr
    assert _contents(out) == new


def test_two_concurrent_codegen_writers_never_break_the_set(tmp_path):
    # Issue 14 item 7: 20 of 20 rounds broke the set before. Each writer either writes its whole set or is
    # refused; the folder ends as one whole set.
    old, new = _sets()
    out = tmp_path / "gen"
    refused = 0
    for _ in range(6):
        # 0.1 s per fsync: each writer holds the lock for about a second, longer than the start-up gap between
        # the two children on a loaded machine (0.01 s left no overlap in 6 rounds once in a loaded CI run)
        a = _child(tmp_path, out, 0, old, delay=0.1, wait=False)
        b = _child(tmp_path, out, 0, new, delay=0.1, wait=False)
        for p in (a, b):
            _, err = p.communicate(timeout=120)
            assert p.returncode in (0, 9), err
            refused += p.returncode == 9
        assert _contents(out) in (old, new)
    assert refused >= 1  # the writers did overlap (each round takes about a second)


def test_stale_temporaries_of_dead_processes_are_swept_and_live_ones_kept(tmp_path):
    # Issue 14 item 8 (folders): a study or codegen killed with -9 left its temporary folder for ever.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".out.{fileio.TMP_TAG}.{dead}.abcd"
    live = tmp_path / f".out.{fileio.TMP_TAG}.{os.getppid()}.efgh"
    other = tmp_path / f".other.{fileio.TMP_TAG}.{dead}.ijkl"  # another folder's: not this writer's to judge
    for d in (stale, live, other):
        d.mkdir()
        (d / "x.h").write_text("partial")
    fileio.write_folder(tmp_path / "out", {"a.txt": "1"})
    assert not stale.exists() and live.exists() and other.exists()


def test_robustness_refuses_a_folder_holding_the_users_robustness_md(tmp_path):
    # Issue 14 item 3: `smartbeam robustness --out DIR` overwrote a user's robustness.md; now the manifest rule.
    d = tmp_path / "mine"
    d.mkdir()
    (d / "robustness.md").write_text("my notes")
    r = subprocess.run([sys.executable, "-m", "smartbeam.cli", "robustness", "--out", str(d), "--samples", "2"],
                       capture_output=True, text=True, env=ENV, timeout=300, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "robustness.md" in r.stderr and "did not write" in r.stderr and "Traceback" not in r.stderr
    assert (d / "robustness.md").read_text() == "my notes"
    assert sorted(p.name for p in d.iterdir()) == ["robustness.md"]


@pytest.mark.parametrize("out", ["", ".", "..", "./"])
def test_out_empty_or_the_working_directory_is_refused(tmp_path, out, capsys):
    # Issue 14, unclear messages: `--out ""` was taken as the current folder (an empty one got the headers), and
    # `--out .` renamed the report over the working directory.
    work = tmp_path / "work"
    work.mkdir()
    cwd = os.getcwd()
    os.chdir(work)
    try:
        assert codegen.main(["--out", out, "--controllers", "lqg_x"]) == 2
        with pytest.raises(fileio.FileInputError, match="empty name|working directory"):
            fileio.check_folder(out)
    finally:
        os.chdir(cwd)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and ("empty name" in err or "working directory" in err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"] and list(work.iterdir()) == []


@pytest.mark.parametrize("sig", ["SIGUSR1", "SIGHUP"])
def test_a_command_ended_by_a_catchable_signal_unwinds_and_leaves_nothing(tmp_path, sig):
    # Item 8: only SIGINT and SIGTERM unwound (the clean-up of temporaries ran); SIGUSR1, SIGHUP... ended Python
    # at once. Now each exits 128 + N after the clean-up.
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "smartbeam.cli", "codegen", "--out", str(tmp_path / "h")],
                            env=ENV, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    bit = 1 << (getattr(signal, sig) - 1)

    def caught():  # the handler is installed: the signal's bit in /proc/<pid>/status SigCgt
        try:
            text = Path(f"/proc/{proc.pid}/status").read_text()
        except OSError:
            return False
        return bool(int(text.split("SigCgt:")[1].split()[0], 16) & bit)

    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None and not caught():
        time.sleep(0.05)
    assert caught(), "the command never installed its handler"
    time.sleep(0.5)  # into the work (the design takes some 10 s)
    assert proc.poll() is None
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
