"""SIGINT and SIGTERM at any moment of a command: one line, status 130 / 143, whole files only."""

import signal
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor

import pytest

from signal_trials import EXPECTED, ROOT, command_env, incomplete_files, temporary_files, trial

MAP = ["map", "--controller", "lqr", "--grid", "4", "--t-final", "0.5", "--chunk-size", "4"]
"""A short map: 4 chunks, one quick compilation, then map.npz, map.png and summary.json."""


def test_is_command_recognises_the_two_ways_to_start_the_command():
    from furuta_jax._internal.interrupts import is_command

    assert is_command(["/v/bin/python", "/v/bin/furuta-jax", "map"])
    assert is_command(["python", "-X", "importtime", "-m", "furuta_jax.cli", "map"])
    assert is_command(["python", "-mfuruta_jax.cli"])
    assert not is_command(["python", "-m", "pytest", "tests"])
    assert not is_command(["python", "-c", "import furuta_jax"])
    assert not is_command(["python", "script.py", "furuta-jax"])


_SCRIPT = textwrap.dedent("""
    import ctypes, os, signal, sys
    from pathlib import Path
    from furuta_jax._internal import atomic, interrupts

    interrupts.install()
    interrupts.set_command("reproduce")
    out = Path(sys.argv[1])
    with atomic.temp_folder(out, "figures") as folder, atomic.atomic_path(folder / "fig3.png") as tmp:
        tmp.write_bytes(b"half a figure")
        with atomic.atomic_path(out / "table1.json") as tmp2:
            tmp2.write_text("{")
            if sys.argv[2] == "native":  # the main thread in native code that never returns to Python
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
                print("ready", flush=True)
                ctypes.CDLL(None).sleep(60)
            else:
                print("ready", flush=True)
                while True:
                    pass
    print("not interrupted", flush=True)
""")


@pytest.mark.parametrize("where", ["python", "native"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_removes_the_temporary_files_and_folders_of_writes_in_progress(tmp_path, where, signum):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT, str(out), where], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=command_env())
    assert proc.stdout.readline().strip() == "ready"
    assert len(temporary_files(out)) == 3  # the folder, the figure in it and the table
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == EXPECTED[signum], stderr
    word = "interrupted" if signum == signal.SIGINT else "terminated"
    assert stderr.splitlines() == [f"furuta-jax reproduce: {word} (files already written are complete)"], stderr
    assert "not interrupted" not in stdout
    assert list(out.iterdir()) == []


@pytest.mark.slow
def test_signals_at_every_moment_of_a_map(tmp_path):
    """Start-up (the first instant the handler is in place), import, compilation and writing, SIGINT and
    SIGTERM (trials run side by side). A signal before the handler is in place (the interpreter's own
    start-up, tens of ms) is Python's to handle and is not judged."""
    plans = [("startup", signal.SIGINT), ("startup", signal.SIGTERM), (1.5, signal.SIGINT), ("compile", signal.SIGINT),
             ("compile", signal.SIGTERM), ("writing", signal.SIGINT), ("writing", signal.SIGTERM)]

    def run(i):
        moment, signum = plans[i]
        out = tmp_path / f"m{i}"
        return trial([*MAP, "--out", str(out)], out, moment, signum, timeout=240)

    with ThreadPoolExecutor(len(plans)) as pool:
        results = list(pool.map(run, range(len(plans))))
    bad = [r for r in results if not r["ok"] and r["handler_installed"] is not False]
    assert not bad, bad
    assert sum(r["hit"] for r in results) >= len(plans) - 1, results  # a moment may come too late, rarely


@pytest.mark.slow
def test_an_interrupted_map_resumes_to_the_whole_map(tmp_path):
    out = tmp_path / "m"
    r = trial([*MAP, "--out", str(out), "--no-progress"], out, "writing", signal.SIGTERM, timeout=240)
    assert r["ok"] and r["hit"], r
    done = subprocess.run([sys.executable, "-m", "furuta_jax.cli", *MAP, "--out", str(out), "--resume", "--no-progress"],
                          env=command_env(), capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert (out / "lqr" / "map.npz").is_file() and (out / "summary.json").is_file()
    assert not temporary_files(out) and not incomplete_files(out)


def test_importing_the_package_leaves_the_signal_handlers_alone():
    # A fresh process: here the package is imported already. Compared with the handlers the process
    # started with, not with Python's defaults (a job started in the background inherits SIGINT ignored).
    code = ("import signal; s = (signal.SIGTERM, signal.SIGINT); before = [signal.getsignal(n) for n in s]; "
            "import furuta_jax; after = [signal.getsignal(n) for n in s]; print(before == after, before, after)")
    r = subprocess.run([sys.executable, "-c", code], env=command_env(), capture_output=True, text=True,
                       timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("True"), r.stdout
