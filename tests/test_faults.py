"""Output folders survive kills, races and bad destinations (ctrl_uncertain.atomic).

A writer runs in a subprocess and is killed (SIGKILL) between every pair of
filesystem steps of the folder replacement; afterwards exactly one complete
output — the old or the new one — is where the user looks, and nothing else of
the user's was touched. Races with a second writer, and with the user creating a
folder at the destination, are injected at the same steps.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ctrl_uncertain import atomic

ATOMIC_FILE = Path(atomic.__file__)
MANIFEST, TAG = "manifest.json", "test.output/1"

# a writer of a small output folder through atomic.staged_folder; atomic.py is loaded
# without the package's __init__ (no numpy, control, ...): a subprocess starts in ~30 ms
WRITER = textwrap.dedent(
    f"""
    import os, signal, sys, types
    from pathlib import Path
    package = types.ModuleType("ctrl_uncertain")  # not its __init__: no heavy imports
    package.__path__ = [{str(ATOMIC_FILE.parent)!r}]
    sys.modules["ctrl_uncertain"] = package
    from ctrl_uncertain import atomic
    dest, label, mode = sys.argv[1], sys.argv[2], sys.argv[3]
    if mode == "fallback":
        atomic.exchange = lambda a, b: False
    import time
    def say(step):
        print(step, time.monotonic(), flush=True)
    atomic.fault_hook = say
    with atomic.staged_folder(dest, {MANIFEST!r}, {TAG!r}) as tmp:
        (tmp / "a.txt").write_text(label)
        if mode == "die-mid-write":
            os.kill(os.getpid(), signal.SIGKILL)
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text(label * 1000)
        atomic.write_manifest(tmp, {MANIFEST!r}, {TAG!r})
    """
)

EXCHANGE_STEPS = ["staged", "written", "locked", "cleaned", "checked", "exchanged", "removed-old"]
FALLBACK_STEPS = ["staged", "written", "locked", "cleaned", "checked", "moved-aside", "moved-in"]
NEW_STEPS = ["staged", "written", "locked", "cleaned", "moved-in", "replaced"]


def _write(dest: Path, label: str, mode: str = "exchange", kill_at: str | None = None):
    env = {k: v for k, v in os.environ.items() if k != atomic.TEST_KILL_ENV}
    if kill_at is not None:
        env[atomic.TEST_KILL_ENV] = kill_at
    return subprocess.run(
        [sys.executable, "-c", WRITER, str(dest), label, mode],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def _snapshot(folder: Path, skip: Path) -> dict:
    """Every file outside ``skip`` and our hidden staging names: path -> (digest, mtime)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if path == skip or skip in path.parents or ".ctrl_uncertain-" in path.name:
            continue
        if path.is_file():
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
            out[str(path.relative_to(folder))] = (digest, path.stat().st_mtime_ns)
    return out


def _complete_output(dest: Path) -> str:
    """The label of the complete output at ``dest`` (fails if it is missing or partial)."""
    assert dest.is_dir(), f"no output folder at {dest}"
    label = (dest / "a.txt").read_text()
    assert (dest / "sub" / "b.txt").read_text() == label * 1000
    assert atomic.foreign_entries(dest, MANIFEST, TAG) == []
    assert (dest / MANIFEST).is_file()
    return label


def _litter(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".ctrl_uncertain-" in p.name)


@pytest.fixture
def home(tmp_path):
    """A user's folder with their own files beside (and a decoy inside) it."""
    (tmp_path / "notes.txt").write_text("my notes")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "batch.npz").write_bytes(b"\x00" * 100)
    (tmp_path / ".out.backup").mkdir()  # looks like ours, is not
    (tmp_path / ".out.backup" / "keep.txt").write_text("keep")
    return tmp_path


@pytest.mark.parametrize(
    ("mode", "steps"),
    [("exchange", EXCHANGE_STEPS), ("fallback", FALLBACK_STEPS)],
)
def test_kill_between_every_step_of_a_replacement(home, mode, steps):
    dest = home / "out"
    assert _write(dest, "old", mode).returncode == 0
    before = _snapshot(home, dest)
    for step in [*steps, "die-mid-write"]:
        how = "die-mid-write" if step == "die-mid-write" else mode
        proc = _write(dest, "new", how, kill_at=None if step == how else step)
        assert proc.returncode == -9, (step, proc.stdout, proc.stderr)
        if mode == "exchange" or step != "moved-aside":
            # no moment without a complete output where the user looks
            assert _complete_output(dest) in ("old", "new"), step
        atomic.recover(dest)  # what the next run (or check) does first
        label = _complete_output(dest)
        assert label == ("new" if step in ("exchanged", "removed-old", "moved-in") else "old")
        assert _snapshot(home, dest) == before, step  # nothing of the user's touched
        assert _write(dest, "old", mode).returncode == 0  # the next run succeeds ...
        assert _complete_output(dest) == "old"
        assert _litter(home) == [], step  # ... and leaves nothing behind
    assert (home / ".out.backup" / "keep.txt").read_text() == "keep"


def test_kill_while_writing_a_new_folder(home):
    dest = home / "fresh"
    for step in NEW_STEPS:
        proc = _write(dest, "new", kill_at=step)
        assert proc.returncode == -9, step
        atomic.recover(dest)
        if step in ("moved-in", "replaced"):
            assert _complete_output(dest) == "new"
        else:
            assert not dest.exists(), step
        assert _write(dest, "again").returncode == 0
        assert _complete_output(dest) == "again" and _litter(home) == []
        shutil.rmtree(dest)


def test_concurrent_writer_before_the_swap(home, monkeypatch):
    dest = home / "out"
    assert _write(dest, "old").returncode == 0

    def other_writer(step):
        if step == "written":  # B finishes while A is between writing and swapping
            assert _write(dest, "B").returncode == 0

    monkeypatch.setattr(atomic, "fault_hook", other_writer)
    with atomic.staged_folder(dest, MANIFEST, TAG) as tmp:
        (tmp / "a.txt").write_text("A")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("A" * 1000)
        atomic.write_manifest(tmp, MANIFEST, TAG)
    assert _complete_output(dest) == "A" and _litter(home) == []


@pytest.mark.parametrize("mode", ["exchange", "fallback"])
def test_concurrent_writer_waits_for_the_swap(home, monkeypatch, mode):
    dest = home / "out"
    assert _write(dest, "old").returncode == 0
    if mode == "fallback":
        monkeypatch.setattr(atomic, "exchange", lambda a, b: False)
    seen = {}

    def start_b(step):
        if step != ("exchanged" if mode == "exchange" else "moved-aside"):
            return
        # B starts while A holds the lock in the middle of its swap
        seen["b"] = subprocess.Popen(
            [sys.executable, "-c", WRITER, str(dest), "B", "exchange"],
            stdout=subprocess.PIPE,
            text=True,
        )
        time.sleep(1.0)  # ample time for B to start and reach the lock
        seen["held until"] = time.monotonic()

    monkeypatch.setattr(atomic, "fault_hook", start_b)
    with atomic.staged_folder(dest, MANIFEST, TAG) as tmp:
        (tmp / "a.txt").write_text("A")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("A" * 1000)
        atomic.write_manifest(tmp, MANIFEST, TAG)
    b = seen["b"]
    out, _ = b.communicate(timeout=60)
    assert b.returncode == 0
    steps = dict(line.split() for line in out.splitlines())
    # B could not even stage (that needs the lock) before A's swap was over
    assert float(steps["staged"]) > seen["held until"]
    assert _complete_output(dest) == "B" and _litter(home) == []


def test_user_folder_landing_at_the_destination_is_never_replaced(home, monkeypatch):
    dest = home / "out"

    def user_creates(step):
        if step == "written":
            dest.mkdir()
            (dest / "mine.txt").write_text("mine")

    monkeypatch.setattr(atomic, "fault_hook", user_creates)
    with (
        pytest.raises(ValueError, match=r"out'.*'mine.txt' and no valid.*did not write"),
        atomic.staged_folder(dest, MANIFEST, TAG) as tmp,
    ):
        (tmp / "a.txt").write_text("A")
        atomic.write_manifest(tmp, MANIFEST, TAG)
    assert (dest / "mine.txt").read_text() == "mine" and _litter(home) == []


def test_swap_checks_what_it_displaced(home, monkeypatch):
    """A folder swapped in between the check and the exchange is put back, not removed."""
    dest = home / "out"
    assert _write(dest, "old").returncode == 0

    def user_swaps(step):
        if step == "checked":
            os.rename(dest, home / "moved-by-user")
            dest.mkdir()
            (dest / "mine.txt").write_text("mine")

    monkeypatch.setattr(atomic, "fault_hook", user_swaps)
    with (
        pytest.raises(ValueError, match="changed while writing"),
        atomic.staged_folder(dest, MANIFEST, TAG) as tmp,
    ):
        (tmp / "a.txt").write_text("A")
        atomic.write_manifest(tmp, MANIFEST, TAG)
    assert (dest / "mine.txt").read_text() == "mine"
    assert _complete_output(home / "moved-by-user") == "old" and _litter(home) == []


def test_live_writers_staging_folder_is_not_stale(home):
    """clean_stale removes a dead writer's staging folder, never a live one's."""
    dest = home / "out"
    with atomic.staged_folder(dest, MANIFEST, TAG) as tmp:
        (tmp / "a.txt").write_text("A")
        atomic.recover(dest)  # another process tidying now must not touch us
        assert (tmp / "a.txt").read_text() == "A"
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("A" * 1000)
        atomic.write_manifest(tmp, MANIFEST, TAG)
    assert _complete_output(dest) == "A"


@pytest.mark.parametrize("name", ["", "   ", ".", "/"])
def test_destinations_refused_before_any_work(home, monkeypatch, name):
    monkeypatch.chdir(home)
    with pytest.raises(ValueError, match="folder"):
        atomic.check_folder_destination(name, MANIFEST, TAG)
    assert (home / "notes.txt").read_text() == "my notes"


def test_foreign_destinations_are_named(home, monkeypatch):
    monkeypatch.chdir(home / "data")
    check = atomic.check_folder_destination
    with pytest.raises(ValueError, match=r"working folder or contains it"):
        check(home, MANIFEST, TAG)
    with pytest.raises(ValueError, match=r"notes.txt'.*exists and is not a folder"):
        check(home / "notes.txt", MANIFEST, TAG)
    backup = re.escape(str(home / ".out.backup"))
    with pytest.raises(ValueError, match=rf"'{backup}'.*'keep.txt' and no valid {MANIFEST}"):
        check(home / ".out.backup", MANIFEST, TAG)
    (home / "link").symlink_to(home / "absent")
    with pytest.raises(ValueError, match="broken symbolic link"):
        check(home / "link", MANIFEST, TAG)
    assert _write(home / "out", "old").returncode == 0
    (home / "out" / "sub" / "extra.txt").write_text("added by the user")
    with pytest.raises(ValueError, match=r"'sub/extra.txt', which no run of ctrl_uncertain"):
        check(home / "out", MANIFEST, TAG)
    # absent (parents are created), empty, or ours: accepted
    assert check(home / "new" / "deeper", MANIFEST, TAG) == home / "new" / "deeper"
    assert not (home / "new").exists()  # a check creates nothing
    (home / "empty").mkdir()
    assert check(home / "empty", MANIFEST, TAG) == home / "empty"
    (home / "out" / "sub" / "extra.txt").unlink()
    assert check(home / "out", MANIFEST, TAG) == home / "out"


def _without_root_powers() -> list[str] | None:
    """A command prefix that runs a child without the power to ignore permissions."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        return None
    return [setpriv, "--bounding-set=-dac_override,-dac_read_search"]


def test_read_only_parent_is_refused_before_any_work(tmp_path):
    prefix = _without_root_powers()
    if prefix is None:
        pytest.skip("running as root without setpriv: permissions cannot be enforced")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    probe = textwrap.dedent(
        f"""
        import sys, types
        package = types.ModuleType("ctrl_uncertain")
        package.__path__ = [{str(ATOMIC_FILE.parent)!r}]
        sys.modules["ctrl_uncertain"] = package
        from ctrl_uncertain import atomic as a
        try:
            a.check_folder_destination({str(ro / "out")!r}, "m", "t")
        except ValueError as exc:
            print(exc)
        """
    )
    try:
        proc = subprocess.run(
            [*prefix, sys.executable, "-c", probe], capture_output=True, text=True, timeout=60
        )
    finally:
        ro.chmod(0o755)
    assert f"cannot write in '{ro}' (Permission denied)" in proc.stdout, proc
    assert list(ro.iterdir()) == []


def test_staging_folder_follows_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        with atomic.staged_folder(tmp_path / "out", MANIFEST, TAG) as tmp:
            (tmp / "f").write_text("x")
            atomic.write_manifest(tmp, MANIFEST, TAG)
    finally:
        os.umask(old)
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "out" / MANIFEST).stat().st_mode & 0o777 == 0o640


def test_sigterm_is_delivered_after_the_swap(home):
    """SIGTERM during the swap waits for it: the output is complete, nothing is left."""
    dest = home / "out"
    assert _write(dest, "old").returncode == 0
    proc = _write(dest, "new", kill_at="exchanged:TERM")
    assert proc.returncode == -15
    assert _complete_output(dest) == "new" and _litter(home) == []
