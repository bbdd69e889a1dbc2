"""Issue 14, items 1, 2, 4, 8 (smartbeam-loop): the temporary made with O_CREAT|O_EXCL beside the target, a
non-regular target refused (--out - for stdout), every catchable signal cleans up, stale temporaries of dead
processes swept, and the settling time needs a quiet period of the slowest mode.

The executable is SMARTBEAM_LOOP when set (a build of this checkout), else smartbeam-loop on PATH."""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import stat
import subprocess
import sys
import time

import pytest


def _exe():
    exe = os.environ.get("SMARTBEAM_LOOP") or shutil.which("smartbeam-loop")
    if exe is None:
        pytest.skip("the native executable is not installed")
    return exe


def _run(*args, cwd=None, **kw):
    return subprocess.run([_exe(), *map(str, args)], capture_output=True, text=True, timeout=120, cwd=cwd, **kw)


def _dead_pid() -> int:
    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True).stdout)


def test_a_link_at_the_old_predictable_temporary_name_is_not_followed(tmp_path):
    # Item 1: `ln -s victim.txt f.csv.tmp.$$; exec smartbeam-loop ... --out f.csv` overwrote victim.txt.
    (tmp_path / "victim.txt").write_text("precious\n")
    r = subprocess.run(["bash", "-c", 'ln -s victim.txt f.csv.tmp.$$; exec "$0" --controller open --scenario initial '
                        '--duration 0.01 --out f.csv', _exe()], cwd=tmp_path, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "victim.txt").read_text() == "precious\n"
    rows = (tmp_path / "f.csv").read_text().splitlines()
    assert rows[0] == "t_s,tip_m,sensor_v,control_v,fault" and len(rows) == 101
    assert not (tmp_path / "f.csv").is_symlink()


@pytest.mark.parametrize("kind", ["fifo", "link_to_stdout", "link_to_file", "folder"])
def test_a_non_regular_target_is_refused_and_left_as_it_was(tmp_path, kind):
    # Item 2: --out onto a FIFO, a device or a link to /proc/self/fd/1 replaced it with a regular file.
    out = tmp_path / "t"
    if kind == "fifo":
        os.mkfifo(out)
    elif kind == "link_to_stdout":
        out.symlink_to("/proc/self/fd/1")
    elif kind == "link_to_file":
        (tmp_path / "real.csv").write_text("mine")
        out.symlink_to("real.csv")
    else:
        out.mkdir()
    before = os.lstat(out)
    r = _run("--controller", "open", "--scenario", "initial", "--duration", "0.01", "--out", out)
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(f"smartbeam-loop: error: --out {out} is ") and r.stderr.count("\n") == 1
    after = os.lstat(out)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["t"] + (["real.csv"] if kind == "link_to_file" else []))


def test_a_character_device_is_refused(tmp_path):
    # As root, `--out /dev/null` replaced the system's /dev/null with a regular file. Never run this against the
    # real /dev/null: a device node of its own (the null device's numbers) in the test's folder.
    dev = tmp_path / "null"
    try:
        os.mknod(dev, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    except (PermissionError, OSError):
        pytest.skip("cannot make a device node here (not root)")
    r = _run("--controller", "open", "--scenario", "initial", "--duration", "0.01", "--out", dev)
    assert r.returncode == 2 and "is not a regular file" in r.stderr
    assert stat.S_ISCHR(os.lstat(dev).st_mode) and [p.name for p in tmp_path.iterdir()] == ["null"]


def test_out_dash_writes_the_record_to_stdout_and_the_summary_to_stderr():
    r = _run("--controller", "LQG-x", "--scenario", "initial", "--duration", "0.001", "--out", "-")
    assert r.returncode == 0, r.stderr
    rows = r.stdout.splitlines()
    assert rows[0] == "t_s,tip_m,sensor_v,control_v,fault" and len(rows) == 11
    assert json.loads(r.stderr)["n_steps"] == 10


@pytest.mark.parametrize("sig", ["SIGUSR1", "SIGUSR2", "SIGALRM", "SIGQUIT"])
def test_every_catchable_signal_removes_the_partial_record(tmp_path, sig):
    # Item 8: SIGUSR1 left <out>.tmp.<pid> (85 MB).
    proc = subprocess.Popen([_exe(), "--controller", "LQG-x", "--scenario", "white-noise", "--duration", "2000",
                             "--out", str(tmp_path / "big.csv")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and not any(p.stat().st_size > 1 << 20 for p in tmp_path.iterdir()):
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be signalled"
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert out == "" and "removed" in err
    assert list(tmp_path.iterdir()) == []


def test_the_file_size_limit_is_one_line_and_leaves_nothing(tmp_path):
    # Item 8 and "unclear messages": `ulimit -f` killed the run with SIGXFSZ and left a 10 MB temporary.
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 20, resource.RLIM_INFINITY))

    r = subprocess.run([_exe(), "--controller", "LQG-x", "--scenario", "white-noise", "--duration", "100",
                        "--out", str(tmp_path / "big.csv")], capture_output=True, text=True, timeout=120,
                       preexec_fn=limit)
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and "file-size limit" in r.stderr and "removed" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_stale_temporaries_of_dead_runs_are_swept_and_others_kept(tmp_path):
    # Item 8: a run killed with -9 leaves its temporary; the next run onto the same target removes it.
    dead, live = _dead_pid(), os.getpid()
    stale = [tmp_path / f".r.csv.tmp.{dead}.abcdef", tmp_path / f"r.csv.tmp.{dead}"]
    kept = [tmp_path / f".r.csv.tmp.{live}.abcdef", tmp_path / f"other.csv.tmp.{dead}", tmp_path / "r.csv.tmp.x"]
    for p in stale + kept:
        p.write_text("partial")
    r = _run("--controller", "open", "--scenario", "initial", "--duration", "0.01", "--out", tmp_path / "r.csv")
    assert r.returncode == 0, r.stderr
    assert not any(p.exists() for p in stale) and all(p.exists() for p in kept)


def test_kill_9_leaves_a_temporary_that_the_next_run_removes(tmp_path):
    proc = subprocess.Popen([_exe(), "--controller", "LQG-x", "--scenario", "white-noise", "--duration", "2000",
                             "--out", str(tmp_path / "big.csv")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end and not any(p.stat().st_size > 1 << 16 for p in tmp_path.iterdir()):
        time.sleep(0.02)
    proc.kill()
    proc.wait(timeout=30)
    left = list(tmp_path.iterdir())
    assert len(left) == 1 and left[0].name.startswith(f".big.csv.tmp.{proc.pid}.")
    assert _run("--controller", "open", "--scenario", "initial", "--duration", "0.01",
                "--out", tmp_path / "big.csv").returncode == 0
    assert [p.name for p in tmp_path.iterdir()] == ["big.csv"]


@pytest.mark.parametrize("controller,duration", [("open", 0.365), ("LQG-x", 0.305)])
def test_a_record_ending_near_a_zero_crossing_is_not_settled(controller, duration):
    # Item 4: open 0.365 s said 0.364 s (true 2.36 s); LQG-x 0.305 s said 0.305 s (true 0.337 s).
    r = _run("--controller", controller, "--scenario", "initial", "--duration", duration)
    s = json.loads(r.stdout)
    assert s["settling_5pct_s"] is None and s["settling_5pct_reason"].startswith("not settled within the record")


def test_a_long_record_gives_the_settling_time(shipped, model):
    """The executable's settling time is the Python reference loop's on the compiled truth plant, by the same
    rule (5 % band, quiet for the slowest design mode's period); 1e-4 s: one sample, the printed resolution."""
    import numpy as np

    from smartbeam.control.metrics import settling_time, slowest_period_s
    from smartbeam.discrete.reference import run_scenario

    bm, _ = model
    rec = run_scenario(shipped, "LQG-x", "initial", 10_000)
    want = settling_time(rec.t, rec.tip, 0.05, quiet_s=slowest_period_s(2 * np.pi * bm.modal.frequencies_hz))
    assert 0.2 < want < 0.9
    s = json.loads(_run("--controller", "LQG-x", "--scenario", "initial", "--duration", 1).stdout)
    assert s["settling_5pct_s"] == pytest.approx(want, abs=1e-4) and "settling_5pct_reason" not in s
