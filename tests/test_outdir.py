"""Output integrity: OutputDir staging/commit/lock/manifest, single-file checks, signals, escaping."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import textwrap

import pytest

from qft import io as qio
from qft.errors import QFTError
from qft.outdir import (
    LOCK_NAME,
    MANIFEST_NAME,
    STAGING_PREFIX,
    OutputDir,
    OutputError,
    check_output_file,
    current_umask,
    escape_control,
    write_file_atomic,
)

TIMEOUT_S = 60


def snapshot(folder):
    """``{relative path: bytes, 'dir', ('link', target) or file type}`` of everything under ``folder``."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            full = os.path.join(dirpath, name)
            rel = os.path.relpath(full, folder)
            if os.path.islink(full):
                out[rel] = ("link", os.readlink(full))
            elif os.path.isdir(full):
                out[rel] = "dir"
            elif not os.path.isfile(full):
                out[rel] = stat.S_IFMT(os.lstat(full).st_mode)  # a FIFO: never open it
            else:
                with open(full, "rb") as fh:
                    out[rel] = fh.read()
    return out


def staging_dirs(folder):
    return [n for n in os.listdir(folder) if n.startswith(STAGING_PREFIX)]


def run_design_like(folder, files, command="design"):
    """One run that writes ``files`` ({name: text}) into ``folder``."""
    with OutputDir(folder, command=command) as out:
        for name, text in files.items():
            out.write_text(name, text)
    return out


def spawn(code, *args):
    """Start ``python -c code`` with line-buffered pipes."""
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code), *map(str, args)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# ----------------------------------------------------------------------------- staging and commit

def test_files_are_staged_then_renamed_into_place(tmp_path):
    d = tmp_path / "run"
    with OutputDir(d, command="design") as out:
        staged = out.write_text("summary.txt", "verdict: PASS\n")
        fig = out.path("nichols.png")
        with open(fig, "wb") as fh:  # what savefig does with the path
            fh.write(b"\x89PNG")
        sub = out.subdir("time")
        qio.write_json(os.path.join(sub, "time.json"), {"passed": True})  # path-like subfolder
        # nothing is in place yet: only the lock and a staging folder
        assert sorted(os.listdir(d)) == sorted([LOCK_NAME, *staging_dirs(d)])
        assert len(staging_dirs(d)) == 1
        assert os.path.dirname(staged) == os.path.join(str(d), staging_dirs(d)[0])
    assert (d / "summary.txt").read_text() == "verdict: PASS\n"
    assert (d / "nichols.png").read_bytes() == b"\x89PNG"
    assert json.loads((d / "time" / "time.json").read_text()) == {"passed": True}
    assert staging_dirs(d) == []
    assert out.written == ["nichols.png", "summary.txt", "time/time.json"]
    manifest = json.loads((d / MANIFEST_NAME).read_text())
    assert manifest["files"] == out.written
    assert manifest["command"] == "design"
    assert manifest["state"] == "complete"
    assert manifest["created_utc"].endswith("Z")


def test_missing_parents_are_created(tmp_path):
    d = tmp_path / "a" / "b" / "c"
    run_design_like(d, {"x.txt": "1"})
    assert (d / "x.txt").read_text() == "1"


def test_stale_outputs_removed_user_files_kept(tmp_path):
    d = tmp_path / "run"
    run_design_like(d, {"summary.txt": "old", "nichols_tracking.png": "old", "design.yaml": "old",
                        "time/step_envelope.png": "old", "time/time.json": "old", "plots/a.png": "old"})
    (d / "notes.txt").write_text("mine")              # the user's own files
    (d / "plots" / "keep.png").write_text("mine")
    out = run_design_like(d, {"summary.txt": "new", "nichols.png": "new"})
    assert snapshot(d) == {
        LOCK_NAME: b"", MANIFEST_NAME: (d / MANIFEST_NAME).read_bytes(),
        "summary.txt": b"new", "nichols.png": b"new", "notes.txt": b"mine",
        "plots": "dir", "plots/keep.png": b"mine",
    }
    assert out.removed == ["design.yaml", "nichols_tracking.png", "plots/a.png", "time/step_envelope.png",
                           "time/time.json"]
    assert json.loads((d / MANIFEST_NAME).read_text())["files"] == ["nichols.png", "summary.txt"]


def test_file_without_manifest_entry_is_never_deleted(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    (d / "nichols_tracking.png").write_text("written by a qft without manifests")
    run_design_like(d, {"nichols.png": "new"})
    assert (d / "nichols_tracking.png").exists()


def test_tampered_manifest_cannot_delete_outside_the_folder(tmp_path):
    d = tmp_path / "run"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "victim.txt").write_text("precious")
    (tmp_path / "outside.txt").write_text("precious")
    d.mkdir()
    os.symlink(elsewhere, d / "link")
    (d / "adir").mkdir()
    (d / MANIFEST_NAME).write_text(json.dumps({"files": [
        "../outside.txt", str(tmp_path / "outside.txt"), "link/victim.txt", "adir", "", 7]}))
    run_design_like(d, {"x.txt": "1"})
    assert (tmp_path / "outside.txt").read_text() == "precious"
    assert (elsewhere / "victim.txt").read_text() == "precious"
    assert (d / "adir").is_dir()
    assert (d / "link").is_symlink()


def test_damaged_manifest_deletes_nothing(tmp_path):
    d = tmp_path / "run"
    run_design_like(d, {"a.txt": "1"})
    (d / MANIFEST_NAME).write_text("{not json")
    run_design_like(d, {"b.txt": "2"})
    assert (d / "a.txt").exists() and (d / "b.txt").exists()


def test_conflict_with_user_directory_changes_nothing(tmp_path):
    d = tmp_path / "run"
    run_design_like(d, {"old.txt": "old"})
    (d / "summary.txt").mkdir()  # the user's folder where a file should go
    before = snapshot(d)
    with pytest.raises(OutputError, match="summary.txt: a directory of that name exists"):
        run_design_like(d, {"a.txt": "1", "summary.txt": "new"})
    assert snapshot(d) == before


def test_file_and_folder_of_the_same_name_is_an_output_error(tmp_path):
    with OutputDir(tmp_path / "run") as out:
        out.write_text("time", "a file")
        with pytest.raises(OutputError, match="cannot stage time/"):
            out.subdir("time")
        with pytest.raises(OutputError, match="cannot stage time/x.json"):
            out.write_text("time/x.json", "x")
        out.abort()
    assert not (tmp_path / "run" / "time").exists()


def test_writing_after_the_block_is_an_error(tmp_path):
    with OutputDir(tmp_path / "run") as out:
        pass
    with pytest.raises(OutputError, match="write inside the with block"):
        out.write_text("late.txt", "x")


# ----------------------------------------------------------------------------- failure leaves DIR as it was

@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt(), SystemExit(143)],
                         ids=["exception", "keyboard-interrupt", "system-exit"])
def test_exception_inside_block_leaves_folder_exactly_as_before(tmp_path, exc):
    d = tmp_path / "run"
    run_design_like(d, {"summary.txt": "old", "time/time.json": "old"})
    (d / "notes.txt").write_text("mine")
    before = snapshot(d)
    with pytest.raises(type(exc)):
        with OutputDir(d, command="design") as out:
            out.write_text("summary.txt", "new")
            out.write_text("extra.txt", "new")
            raise exc
    assert snapshot(d) == before
    assert staging_dirs(d) == []


def test_abort_discards_and_commits_nothing(tmp_path):
    d = tmp_path / "run"
    run_design_like(d, {"summary.txt": "old"})
    before = snapshot(d)
    with OutputDir(d) as out:
        out.write_text("summary.txt", "new")
        out.abort()
    assert snapshot(d) == before


# ----------------------------------------------------------------------------- lock

HOLD_LOCK = """
    import sys
    from qft.outdir import OutputDir
    with OutputDir(sys.argv[1]) as out:
        out.write_text("from-child.txt", "child")
        print("locked", flush=True)
        sys.stdin.read()  # hold the lock until the test closes stdin (or kills us)
"""


def test_second_run_on_same_folder_is_refused_while_lock_held(tmp_path):
    d = tmp_path / "run"
    with spawn(HOLD_LOCK, d) as proc:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(OutputError, match=r"another qft run is writing here \(lock held\)"):
            with OutputDir(d):
                pass
        proc.stdin.close()
        assert proc.wait(TIMEOUT_S) == 0, proc.stderr.read()
    assert (d / "from-child.txt").read_text() == "child"
    run_design_like(d, {"mine.txt": "1"})  # free again once the child finished


def test_second_run_in_the_same_process_is_refused(tmp_path):
    with OutputDir(tmp_path / "run"):
        with pytest.raises(OutputError, match="lock held"):
            with OutputDir(tmp_path / "run"):
                pass


def test_lock_of_killed_process_is_released_and_its_staging_cleaned(tmp_path):
    d = tmp_path / "run"
    with spawn(HOLD_LOCK, d) as proc:
        assert proc.stdout.readline().strip() == "locked"
        assert len(staging_dirs(d)) == 1  # SIGKILL cannot clean this up
        proc.kill()
        assert proc.wait(TIMEOUT_S) == -signal.SIGKILL
    assert len(staging_dirs(d)) == 1
    with OutputDir(d) as out:
        out.write_text("a.txt", "1")
        assert len(staging_dirs(d)) == 1  # only ours
    assert staging_dirs(d) == []
    assert not (d / "from-child.txt").exists()


def test_output_error_is_a_qft_error_and_an_os_error():
    assert issubclass(OutputError, QFTError) and issubclass(OutputError, OSError)
    assert str(OutputError("--out x: bad")) == "--out x: bad"


# ----------------------------------------------------------------------------- permissions

@pytest.fixture
def umask():
    old = os.umask(0o022)
    os.umask(old)

    def set_umask(value):
        os.umask(value)
    yield set_umask
    os.umask(old)


@pytest.mark.parametrize("mask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o002, 0o664, 0o775)])
def test_permissions_follow_umask(tmp_path, umask, mask, file_mode, dir_mode):
    umask(mask)
    assert current_umask() == mask
    d = tmp_path / "run"
    with OutputDir(d) as out:
        out.write_text("summary.txt", "x")
        with open(out.path("fig.png"), "wb") as fh:
            fh.write(b"png")
        qio.write_json(out.path("time/time.json"), {})  # io writer into the staging folder
    for name in ("summary.txt", "fig.png", "time/time.json", MANIFEST_NAME, LOCK_NAME):
        assert stat.S_IMODE(os.stat(d / name).st_mode) == file_mode, name
    for name in (".", "time"):
        assert stat.S_IMODE(os.stat(d / name).st_mode) == dir_mode, name
    qio.write_text(tmp_path / "single.txt", "x")
    write_file_atomic(tmp_path / "report.json", "{}\n")
    for name in ("single.txt", "report.json"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == file_mode, name


# ----------------------------------------------------------------------------- refused targets

def _fifo(tmp_path):
    path = tmp_path / "fifo"
    os.mkfifo(path)
    return path


def _link_to_zero(tmp_path):
    path = tmp_path / "zero"
    os.symlink("/dev/zero", path)
    return path


def _regular(tmp_path):
    path = tmp_path / "file.txt"
    path.write_text("keep me")
    return path


def _dangling(tmp_path):
    path = tmp_path / "dangling"
    os.symlink(tmp_path / "nowhere", path)
    return path


@pytest.mark.parametrize("make, message", [
    (lambda t: "/dev/null", "refusing to write under /dev"),
    (_fifo, "is a FIFO"),
    (_link_to_zero, "refusing to write under /dev"),
    (lambda t: "/proc/self/status", "refusing to write under /proc"),
    (lambda t: "/sys/kernel", "refusing to write under /sys"),
    (_regular, "exists and is a regular file, not a directory"),
    (_dangling, "dangling symlink"),
], ids=["dev-null", "fifo", "symlink-dev-zero", "proc", "sys", "regular-file", "dangling-symlink"])
def test_output_dir_refuses(tmp_path, make, message):
    target = make(tmp_path)
    before = snapshot(tmp_path)
    with pytest.raises(OutputError, match=message) as info:
        with OutputDir(target, option="--out"):
            pass
    assert str(info.value).startswith(f"--out {target}: ")
    assert snapshot(tmp_path) == before


def test_output_dir_refuses_a_symlink_to_a_regular_file(tmp_path):
    os.symlink(_regular(tmp_path), tmp_path / "link")
    with pytest.raises(OutputError, match="is a symlink to a regular file, not a directory"):
        with OutputDir(tmp_path / "link"):
            pass


def test_output_dir_that_cannot_be_created(tmp_path):
    _regular(tmp_path)
    with pytest.raises(OutputError, match="cannot be created"):
        with OutputDir(tmp_path / "file.txt" / "sub"):
            pass


def test_output_dir_through_symlink_to_directory_is_allowed(tmp_path):
    (tmp_path / "real").mkdir()
    os.symlink(tmp_path / "real", tmp_path / "link")
    run_design_like(tmp_path / "link", {"a.txt": "1"})
    assert (tmp_path / "real" / "a.txt").read_text() == "1"


@pytest.mark.parametrize("make, message", [
    (lambda t: "/dev/null", "refusing to write under /dev"),
    (lambda t: "/dev/stdout", "refusing to write under /dev"),
    (_fifo, "is a FIFO"),
    (_link_to_zero, "refusing to write under /dev"),
    (lambda t: "/proc/self/status", "refusing to write under /proc"),
    (lambda t: t, "is a directory"),
], ids=["dev-null", "dev-stdout", "fifo", "symlink-dev-zero", "proc", "directory"])
def test_single_file_output_refuses(tmp_path, make, message):
    target = make(tmp_path)
    with pytest.raises(OutputError, match=message) as info:
        check_output_file(target, option="--json")
    assert str(info.value).startswith(f"--json {target}: ")
    with pytest.raises(OutputError, match=message):  # and never blocks on a FIFO
        write_file_atomic(target, "{}", option="--json")
    with pytest.raises(OutputError, match=message):
        qio.write_json(target, {})


def test_single_file_output_refuses_a_socket(tmp_path):
    import socket

    path = str(tmp_path / "sock")
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(path)
        with pytest.raises(OutputError, match="is a socket"):
            check_output_file(path)


def test_single_file_output_allows_stdout_regular_files_and_new_files(tmp_path, capsys):
    check_output_file("-")
    write_file_atomic("-", '{"a": 1}\n')
    assert capsys.readouterr().out == '{"a": 1}\n'
    existing = _regular(tmp_path)
    check_output_file(existing)
    write_file_atomic(existing, "new\n")
    assert existing.read_text() == "new\n"
    write_file_atomic(tmp_path / "new" / "r.json", "{}\n")
    assert (tmp_path / "new" / "r.json").read_text() == "{}\n"
    assert [n for n in os.listdir(tmp_path) if n.startswith(".tmp-")] == []


def test_atomic_path_leaves_target_untouched_on_error(tmp_path):
    target = _regular(tmp_path)
    with pytest.raises(RuntimeError):
        with qio.atomic_path(target) as tmp:
            with open(tmp, "w") as fh:
                fh.write("half")
            raise RuntimeError("boom")
    assert target.read_text() == "keep me"
    assert sorted(os.listdir(tmp_path)) == ["file.txt"]


# ----------------------------------------------------------------------------- signals

SIGNAL_CHILD = """
    import sys, time
    from qft.outdir import OutputDir, install_signal_handlers
    assert install_signal_handlers()
    with OutputDir(sys.argv[1], command="design") as out:
        out.write_text("summary.txt", "new")
        out.write_text("time/new.json", "new")
        print("ready", flush=True)
        time.sleep(60)
    print("not reached", flush=True)
"""


@pytest.mark.parametrize("signum, returncode", [(signal.SIGTERM, 143), (signal.SIGINT, -signal.SIGINT)],
                         ids=["sigterm", "sigint"])
def test_signal_in_the_middle_of_a_block_leaves_folder_as_before(tmp_path, signum, returncode):
    d = tmp_path / "run"
    run_design_like(d, {"summary.txt": "old", "nichols.png": "old"})
    before = snapshot(d)
    with spawn(SIGNAL_CHILD, d) as proc:
        assert proc.stdout.readline().strip() == "ready"
        assert len(staging_dirs(d)) == 1
        proc.send_signal(signum)
        assert proc.wait(TIMEOUT_S) == returncode, proc.stderr.read()
        assert proc.stdout.read() == ""
    assert staging_dirs(d) == []
    assert snapshot(d) == before


def test_signal_during_deferred_section_is_raised_at_its_end():
    code = """
        import os, signal, time
        from qft.outdir import deferred_signals, install_signal_handlers
        install_signal_handlers()
        with deferred_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)
            print("finished the critical section", flush=True)
        print("not reached", flush=True)
    """
    with spawn(code) as proc:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 143, err
    assert out == "finished the critical section\n"


def test_ignored_sighup_stays_ignored():
    code = """
        import os, signal
        from qft.outdir import install_signal_handlers
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        install_signal_handlers()
        os.kill(os.getpid(), signal.SIGHUP)
        print(signal.getsignal(signal.SIGHUP) is signal.SIG_IGN, flush=True)
    """
    with spawn(code) as proc:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    assert (proc.returncode, out) == (0, "True\n"), err


# ----------------------------------------------------------------------------- names

@pytest.mark.parametrize("name", [
    "", "/etc/passwd", "../x", "a/../b", "a/./b", ".", "..", "a//b", "a/", "x\x00y", "x\ny", "x\ty",
    "x\x1b[31m", "x\x7f", "x\x85", "x\u202ey", "x\u2066y",
    MANIFEST_NAME, LOCK_NAME, STAGING_PREFIX + "abc/x", ".qft-tmp-1",
])
def test_unsafe_or_reserved_names_are_refused(tmp_path, name):
    d = tmp_path / "run"
    with OutputDir(d) as out:
        with pytest.raises(ValueError):
            out.write_text(name, "x")
        with pytest.raises(ValueError):
            out.path(name)
        with pytest.raises(ValueError):
            out.subdir(name)
    assert out.written == []


def test_names_that_are_fine(tmp_path):
    d = tmp_path / "run"
    with OutputDir(d) as out:
        out.write_text(".hidden", "1")
        out.write_text("a b/ü.txt", "2")
        out.subdir("time").write_text(".qft-not-reserved-below-top", "3")
        out.subdir("time").subdir("deep").write_bytes("x.bin", b"\x00\x01")
        with pytest.raises(ValueError):
            out.subdir("time").write_text("../escape", "x")
    assert out.written == [".hidden", "a b/ü.txt", "time/.qft-not-reserved-below-top", "time/deep/x.bin"]
    assert (d / "time" / "deep" / "x.bin").read_bytes() == b"\x00\x01"


def test_non_string_name_is_a_type_error(tmp_path):
    with OutputDir(tmp_path / "run") as out:
        with pytest.raises(TypeError):
            out.write_text(b"bytes.txt", "x")


# ----------------------------------------------------------------------------- escape_control

@pytest.mark.parametrize("text, expected", [
    ("plain name.txt", "plain name.txt"),
    ("keeps\nnewline\tand tab", "keeps\nnewline\tand tab"),
    ("\x1b[2Jwiped", "\\x1b[2Jwiped"),
    ("bell\x07", "bell\\x07"),
    ("nul\x00", "nul\\x00"),
    ("cr\rover", "cr\\rover".replace("\\r", "\\x0d")),
    ("del\x7f", "del\\x7f"),
    ("c1\x9b31m", "c1\\x9b31m"),
    ("evil\u202egnp.exe", "evil\\u202egnp.exe"),
    ("\u202a\u202b\u202c\u202d", "\\u202a\\u202b\\u202c\\u202d"),
    ("\u2066x\u2069", "\\u2066x\\u2069"),
    ("ok \u2065 \u202f \u00e9", "ok \u2065 \u202f \u00e9"),
    ("bad\udcffbyte", "bad\\udcffbyte"),
])
def test_escape_control(text, expected):
    assert escape_control(text) == expected


def test_error_messages_escape_the_path(tmp_path):
    target = tmp_path / "f\x1b[31mx"
    target.write_text("file")
    with pytest.raises(OutputError) as info:
        with OutputDir(target):
            pass
    assert "\x1b" not in str(info.value)
    assert "f\\x1b[31mx" in str(info.value)


def test_an_output_is_never_an_input_nor_another_output(tmp_path):
    """qft check --json/--junit onto the spec, or both onto one file: exit 2 and the spec intact."""
    import shutil

    from qft_cli.main import run

    spec = tmp_path / "s.yaml"
    shutil.copy("specs/pitch_handshaped.yaml", spec)
    before = spec.read_text()
    assert run(["check", str(spec), "--points", "200", "--json", str(spec)]) == 2
    assert run(["check", str(spec), "--points", "200", "--junit", str(spec)]) == 2
    assert spec.read_text() == before
    out = tmp_path / "r.out"
    assert run(["check", str(spec), "--points", "200", "--json", str(out), "--junit", str(out)]) == 2
    assert not out.exists()
    assert run(["check", str(spec), "--points", "200", "--json", "-", "--junit", "-"]) == 2


def test_a_run_never_deletes_nor_replaces_its_input_in_its_output_folder(tmp_path):
    """An earlier run's file used as this run's input (DIR/design.yaml with --out DIR): exit 2, nothing lost."""
    import json
    import shutil

    from qft.outdir import MANIFEST_NAME, OutputDir, OutputError
    from qft_cli.main import run

    d = tmp_path / "d"
    d.mkdir()
    spec = d / "design.yaml"
    shutil.copy("specs/pitch_handshaped.yaml", spec)
    (d / MANIFEST_NAME).write_text(json.dumps({"format": "qft-output-manifest", "files": ["design.yaml"]}))
    before = spec.read_text()
    for argv in (["bounds", str(spec), "--out", str(d)], ["check", str(spec), "--points", "200", "--time", str(d)]):
        assert run(argv) == 2, argv
        assert spec.read_text() == before
    # a file the run would write under the input's name: refused at commit, the input kept
    (d / MANIFEST_NAME).unlink()
    with pytest.raises(OutputError, match="holds the input"):
        with OutputDir(d, inputs=(spec,)) as od:
            od.write_text("design.yaml", "replaced")
    assert spec.read_text() == before
