"""How runs end, through real processes (``python -m gdmesh``): every exit code of
gdmesh.errors.EXIT_CODES with its one line on stderr and never a traceback, never a
partial output file; the environment failing under the program (a reader that
goes away, a full disk, a file size limit, too little memory, Ctrl-C and SIGTERM,
a read-only install with no writable home); -v/-q after the subcommand.

A fault that is hard to make on demand (a failed certificate, a bug, a signal at
the moment a temporary file exists) is put in by a few lines of Python run before
the same entry point (``inject``); everything else is the real thing: real pipes,
/dev/full, setrlimit, signals, unprivileged users.
"""

from __future__ import annotations

import os
import re
import resource
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import SAMPLES

from gdmesh.cli import cli
from gdmesh.cli.faults import fault_of
from gdmesh.errors import (EXIT_BAD_INPUT, EXIT_CODES, EXIT_FAILED, EXIT_INTERNAL, EXIT_JAMMED, EXIT_MEMORY,
                           EXIT_OUTPUT)

REPO = Path(__file__).resolve().parent.parent
UNIT = SAMPLES / "unit_cell.csv"
FIG1 = SAMPLES / "fig1_700.csv"
BIMODAL = SAMPLES / "fig4_bimodal.json"
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux's /proc and limits")
needs_dev_full = pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full here")


def gdmesh(*args, inject: str = "", **kwargs) -> subprocess.CompletedProcess:
    """``python -m gdmesh ARGS`` (or, with ``inject``, that Python code first, then the same entry point)."""
    if inject:
        code = textwrap.dedent(inject) + "\nimport sys\nsys.argv[0] = 'gdmesh'\nfrom gdmesh.cli import main\nmain()\n"
        command = [sys.executable, "-c", code]
    else:
        command = [sys.executable, "-m", "gdmesh"]
    kwargs.setdefault("capture_output", "stdout" not in kwargs)
    return subprocess.run(command + [str(a) for a in args], timeout=600, **kwargs)


def popen(*args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "gdmesh", *map(str, args)], **kwargs)


def one_line(stderr: bytes) -> str:
    text = stderr.decode()
    assert "Traceback" not in text and text.count("\n") == 1, text
    return text


# ---------------------------------------------------------------- the table


def test_every_code_is_in_the_readme_and_in_help():
    readme = (REPO / "README.md").read_text()
    section = readme.split("### Exit codes", 1)[1].split("\n## ", 1)[0]
    rows = dict(re.findall(r"^\| (\d+) \| (.+?) \|$", section, re.MULTILINE))
    assert {int(c) for c in rows} == {code for code, _ in EXIT_CODES}
    help_text = gdmesh("--help").stdout.decode()
    for code, meaning in EXIT_CODES:
        assert re.search(rf"^\s+{code}\s+{re.escape(meaning)}$", help_text, re.MULTILINE), (code, help_text)
    assert len({code for code, _ in EXIT_CODES}) == len(EXIT_CODES)


# ---------------------------------------------------------------- 1, 2, 3, 70: results and bugs


def test_a_failed_certificate_is_exit_1_and_writes_nothing(tmp_path):
    inject = """
        import gdmesh.partition.build as build
        real = build.certify
        def certify(*args, **kwargs):
            c = real(*args, **kwargs)
            return {**c, "ok": False, "failures": ["an injected failure"]}
        build.certify = certify
    """
    r = gdmesh("mesh", UNIT, "-o", tmp_path / "out.msh", inject=inject)
    assert r.returncode == EXIT_FAILED
    assert one_line(r.stderr) == "gdmesh: error: the partition failed its certificate: an injected failure\n"
    assert list(tmp_path.iterdir()) == []


def test_bad_input_is_exit_2(tmp_path):
    r = gdmesh("info", tmp_path / "missing.csv")
    assert r.returncode == EXIT_BAD_INPUT and r.stdout == b""
    assert one_line(r.stderr) == f"gdmesh: error: {tmp_path / 'missing.csv'}: no such file\n"


def test_a_jammed_packing_is_exit_3_not_1(tmp_path):
    out = tmp_path / "discs.csv"
    r = gdmesh("generate", "--fraction", "0.6", "--radius", "0.05", "--box", "0,0,1,1", "--seed", "1",
               "--max-attempts", "2000", "-o", out)
    assert r.returncode == EXIT_JAMMED
    assert one_line(r.stderr).startswith("gdmesh: error: RSA jammed at area fraction 0.")
    assert not out.exists()


def test_a_bug_is_one_line_exit_70_and_its_traceback_under_vv(tmp_path):
    inject = """
        import gdmesh.cli.info as info
        def summary(inc, check):
            return 1 / 0
        info.summary = summary
    """
    r = gdmesh("info", UNIT, inject=inject)
    assert r.returncode == EXIT_INTERNAL and r.stdout == b""
    line = one_line(r.stderr)
    assert line.startswith("gdmesh: internal error: ZeroDivisionError: division by zero (a bug in gdmesh")
    assert "please report it" in line and "-vv" in line
    r = gdmesh("-vv", "info", UNIT, inject=inject)
    text = r.stderr.decode()
    assert r.returncode == EXIT_INTERNAL and "Traceback (most recent call last)" in text
    assert "in summary" in text and text.endswith(line)


def test_fault_of_names_each_class():
    assert fault_of(MemoryError()).code == EXIT_MEMORY
    assert fault_of(OSError(28, "No space left on device")).code == EXIT_OUTPUT
    assert fault_of(RuntimeError("cannot cache function 'f': no locator available for file 'x.py'")).code == \
        EXIT_OUTPUT
    bug = fault_of(ValueError("two\nlines"))
    assert bug.code == EXIT_INTERNAL and bug.internal and "\n" not in bug.message


# ---------------------------------------------------------------- 141: the reader went away


@pytest.mark.parametrize("args,read", [
    (["mesh", FIG1, "-o", "-", "--format", "msh"], "line"),  # gdmesh mesh ... | head -1
    (["partition", FIG1], 10),  # gdmesh partition ... | head -c 10
    (["partition", FIG1, "-o", "-", "--format", "npz"], 10),
    (["plot", FIG1, "-o", "-", "--format", "png"], 10),
    (["generate", "-n", "20000", "--radius", "0.001", "--box", "0,0,1,1", "--seed", "1", "-o", "-"], "line"),
], ids=["mesh-head-1", "partition-head-c", "partition-npz", "plot", "generate"])
def test_a_broken_pipe_ends_quietly_by_sigpipe(args, read):
    """As ``yes | head`` ends: killed by SIGPIPE (the shell says 141), nothing on stderr."""
    p = popen(*args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    got = p.stdout.readline() if read == "line" else p.stdout.read(read)
    p.stdout.close()  # the reader goes away
    err = p.stderr.read()
    p.wait(600)
    assert got  # (it did write)
    assert p.returncode == -signal.SIGPIPE and err == b""


def test_a_broken_pipe_is_141_in_the_shell():
    script = f'{sys.executable} -m gdmesh mesh {FIG1} -o - --format msh | head -1; echo "status ${{PIPESTATUS[0]}}"'
    r = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=600)
    assert r.stdout == "$MeshFormat\nstatus 141\n" and r.stderr == ""


# ---------------------------------------------------------------- 4: the system refused a write


@pytest.mark.parametrize("args", [
    ["info", UNIT], ["info", "--json", UNIT], ["partition", UNIT], ["mesh", UNIT, "-o", "-", "--format", "msh"],
    ["plot", UNIT, "--dpi", "20", "-o", "-", "--format", "png"], ["conductivity", UNIT, "--contrast", "10"],
    ["generate", "-n", "5", "--radius", "0.03", "--box", "0,0,1,1", "--seed", "1", "-o", "-"],
], ids=lambda a: "-".join(str(x) for x in a[:2] if not str(x).startswith("/")))
@needs_dev_full
def test_stdout_on_a_full_disk_is_one_line_exit_4(args):
    with open("/dev/full", "wb") as full:
        r = gdmesh(*args, stdout=full, stderr=subprocess.PIPE)
    assert r.returncode == EXIT_OUTPUT
    assert one_line(r.stderr) == "gdmesh: error: cannot write standard output: No space left on device\n"


@needs_dev_full
def test_the_certificate_on_a_full_stdout_is_exit_4(tmp_path):
    with open("/dev/full", "wb") as full:
        r = gdmesh("partition", UNIT, "--check", "-o", tmp_path / "p.npz", stdout=full, stderr=subprocess.PIPE)
    assert r.returncode == EXIT_OUTPUT and "cannot write standard output" in one_line(r.stderr)


def _file_size_limit(size):
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory):
    """Mesh and partition run once, so that their compiled loops are cached before a test
    limits the file size (numba writing its cache is not the write under test)."""
    folder = tmp_path_factory.mktemp("warm")
    for command, suffix in (("mesh", ".msh"), ("partition", ".npz")):
        assert gdmesh(command, BIMODAL, "-o", folder / f"warm{suffix}").returncode == 0


@pytest.mark.parametrize("fmt", ["msh", "vtu", "npz", "json"])
def test_a_file_too_large_keeps_the_old_file_and_leaves_no_temporary(tmp_path, warm_cache, fmt):
    """RLIMIT_FSIZE (a quota, as any user can set it): the write fails part way (Python
    ignores SIGXFSZ, so the write says EFBIG); the old file stays, whole."""
    command = "partition" if fmt in ("npz", "json") else "mesh"
    out = tmp_path / f"out.{fmt}"
    out.write_bytes(b"the old file\n")
    r = gdmesh(command, BIMODAL, "-o", out, preexec_fn=_file_size_limit(8000))  # (each output is > 14 kB)
    assert r.returncode == EXIT_OUTPUT
    assert one_line(r.stderr) == f"gdmesh: error: cannot write {out}: File too large\n"
    assert out.read_bytes() == b"the old file\n" and os.listdir(tmp_path) == [out.name]


@linux_only
@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("unshare"), reason="a tmpfs mount needs root")
def test_a_full_file_system_keeps_the_old_file(tmp_path):
    """A real full disk: a 256 KiB tmpfs, in a mount namespace of its own."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    script = (f"mount -t tmpfs -o size=256k none {mnt} && printf 'old\\n' > {mnt}/out.msh && "
              f"{sys.executable} -m gdmesh mesh {FIG1} -o {mnt}/out.msh; echo \"status $?\"; ls -a {mnt}; "
              f"cat {mnt}/out.msh")
    r = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=600)
    if "mount" in r.stderr and "status" not in r.stdout:
        pytest.skip(f"no tmpfs mount here: {r.stderr.strip()}")
    assert r.stderr == f"gdmesh: error: cannot write {mnt}/out.msh: No space left on device\n"
    assert r.stdout == f"status {EXIT_OUTPUT}\n.\n..\nout.msh\nold\n"


# ---------------------------------------------------------------- 5: memory


@linux_only
def test_out_of_memory_is_one_line_exit_5(tmp_path):
    """A real refusal: an address-space limit of 1 GiB, and a request for 10^7 discs."""
    out = tmp_path / "discs.csv"
    limit = 1 << 30
    r = gdmesh("generate", "-n", "1e7", "--radius", "1e-6", "--box", "0,0,1,1", "--seed", "1", "-o", out,
               preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit)))
    assert r.returncode == EXIT_MEMORY
    assert one_line(r.stderr).startswith("gdmesh: error: out of memory: Unable to allocate ")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- 130, 143: signals


_SIGNAL_AT_PUBLISH = """
    import os, signal
    import gdmesh.io.atomic as atomic
    real = atomic._publish
    def publish(tmp, target):
        assert os.path.exists(tmp)  # (the temporary file is there now)
        os.kill(os.getpid(), signal.{name})
        real(tmp, target)
    atomic._publish = publish
"""


@pytest.mark.parametrize("name,line", [("SIGINT", "interrupted"), ("SIGTERM", "terminated")])
def test_a_signal_while_writing_removes_the_temporary_and_keeps_the_old_file(tmp_path, name, line):
    out = tmp_path / "out.msh"
    out.write_bytes(b"the old file\n")
    r = gdmesh("mesh", UNIT, "-o", out, inject=_SIGNAL_AT_PUBLISH.format(name=name))
    assert r.returncode == -getattr(signal, name)  # (dead of the signal: the shell says 128 + signal)
    assert one_line(r.stderr) == f"gdmesh: {line}\n"
    assert os.listdir(tmp_path) == ["out.msh"] and out.read_bytes() == b"the old file\n"


@linux_only
@pytest.mark.parametrize("signum,line,status", [(signal.SIGINT, "interrupted", 130),
                                               (signal.SIGTERM, "terminated", 143)])
def test_a_signal_from_outside_is_one_line_and_128_plus_its_number(signum, line, status):
    """Sent while gdmesh waits for its input on stdin (a read of descriptor 0, seen in /proc)."""
    p = subprocess.Popen(["bash", "-c", f'{sys.executable} -m gdmesh info -; echo "status $?"'],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    child = _wait_for_read_of_stdin(p.pid)
    os.kill(child, signum)
    out, err = p.communicate(timeout=60)
    assert out == f"status {status}\n".encode()
    assert err.decode().startswith(f"gdmesh: {line}\n") and "Traceback" not in err.decode()  # (bash adds its own
    # "Terminated" for a child killed by SIGTERM)


def _wait_for_read_of_stdin(bash_pid: int, timeout: float = 120) -> int:
    """The pid of bash's python child once it blocks in read(0, ...)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for child in Path(f"/proc/{bash_pid}/task/{bash_pid}/children").read_text().split():
            try:
                syscall = Path(f"/proc/{child}/syscall").read_text().split()
            except OSError:
                continue
            if syscall[:2] == ["0", "0x0"]:  # read(0, ...)
                return int(child)
        time.sleep(0.05)
    pytest.fail("gdmesh never read its stdin")


# ---------------------------------------------------------------- a read-only install


def _run_as(user: int | None, env: dict, *args):
    """gdmesh as another user (setpriv: root cannot be kept out of a directory otherwise)."""
    prefix = [] if user is None else ["setpriv", f"--reuid={user}", f"--regid={user}", "--clear-groups"]
    return subprocess.run(prefix + [sys.executable, "-m", "gdmesh", *map(str, args)], env=env, cwd="/",
                          capture_output=True, timeout=900)


@pytest.fixture
def read_only_install(tmp_path_factory):
    """(run, install, scratch): gdmesh's sources installed (as a site directory lays them out) into a
    directory its user cannot write, with a HOME it cannot write, TMPDIR a scratch directory of its
    own. As root the runs are as 'nobody' (setpriv), else as this user with the modes removed."""
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("root, and no setpriv to run as an unprivileged user: root writes any directory")
        user = 65534
    else:
        user = None
    top = Path(tempfile.mkdtemp(prefix="gdmesh-ro-"))  # (outside pytest's 0700 tree: 'nobody' must reach it)
    top.chmod(0o755)
    install = top / "site"
    shutil.copytree(REPO / "gdmesh", install / "gdmesh", ignore=shutil.ignore_patterns("__pycache__"))
    home, scratch = top / "home", top / "tmp"
    home.mkdir()
    scratch.mkdir()
    data = top / "plain.csv"  # numbers only: the CSV reader's compiled scan runs (and is cached)
    data.write_text("# box: 0,0,4,4\nx,y,r\n1,1,0.5\n3,3,0.5\n")
    for path in [install, *install.rglob("*")]:
        path.chmod(path.stat().st_mode & ~0o222)
    home.chmod(0o555)
    if user is not None:
        os.chown(scratch, user, user)
        data.chmod(0o644)
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home), "TMPDIR": str(scratch),
           "PYTHONPATH": str(install), "PYTHONDONTWRITEBYTECODE": "1"}

    def run(*args, **extra):
        return _run_as(user, {**env, **extra}, *args)

    yield run, install, scratch, data
    for path in [install, *install.rglob("*")]:
        path.chmod(path.stat().st_mode | 0o200)
    shutil.rmtree(top)


def test_a_read_only_install_without_a_writable_home_runs_and_caches(read_only_install):
    run, install, scratch, data = read_only_install
    r = run("info", data)
    assert r.returncode == 0, r.stderr.decode()
    assert r.stderr == b"" and b"inclusions:      2" in r.stdout
    caches = [p for p in scratch.glob("gdmesh-*/*") if p.is_dir()]  # TMPDIR/gdmesh-UID/<dir>_<sha1>
    compiled = sorted(p for c in caches for p in c.glob("*.nbi"))
    assert compiled and any("plain_csv" in p.name for p in compiled)
    stamp = next(scratch.glob("gdmesh-*/gdmesh_*/numba-sources.sha256"))
    before = {p: p.stat().st_mtime_ns for p in compiled}
    assert run("info", data).returncode == 0
    assert {p: p.stat().st_mtime_ns for p in compiled} == before  # loaded, not compiled again

    # a changed source (an upgrade): the stamp clears the caches of every file
    grid = install / "gdmesh" / "geometry" / "grid.py"
    grid.chmod(0o644)
    grid.write_text(grid.read_text() + "\n# changed\n")
    grid.chmod(0o444)
    old_stamp = stamp.read_text()
    assert run("info", data).returncode == 0
    assert stamp.read_text() != old_stamp
    assert all(p.stat().st_mtime_ns != before[p] for p in compiled if p.exists())


def test_a_read_only_install_uses_xdg_cache_home_or_numba_cache_dir(read_only_install):
    run, install, scratch, data = read_only_install
    xdg = scratch / "xdg"
    r = run("info", data, XDG_CACHE_HOME=str(xdg))
    assert r.returncode == 0, r.stderr.decode()
    assert list((xdg / "gdmesh").glob("inclusions_*/plain_csv*.nbi"))
    mine = scratch / "mine"
    r = run("info", data, NUMBA_CACHE_DIR=str(mine), XDG_CACHE_HOME=str(xdg / "unused"))
    assert r.returncode == 0, r.stderr.decode()
    assert list(mine.glob("inclusions_*/plain_csv*.nbi")) and not (xdg / "unused").exists()


def test_cache_path_is_numbas():
    """The stamp's directory is where numba's own locator puts a NUMBA_CACHE_DIR cache."""
    from numba.core.caching import UserProvidedCacheLocator

    from gdmesh._kernel_cache import cache_path

    source = REPO / "gdmesh" / "inclusions" / "plain_csv.py"
    ours = cache_path(source.parent, "/somewhere")
    assert str(ours) == os.path.join("/somewhere", UserProvidedCacheLocator.get_suitable_cache_subpath(str(source)))


def test_the_stamp_clears_a_numba_cache_dir_too(tmp_path):
    from gdmesh._kernel_cache import STAMP, cache_path, refresh_kernel_cache

    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "a.py").write_text("x = 1\n")
    (root / "sub" / "b.py").write_text("y = 2\n")
    base = str(tmp_path / "cache")
    folder = cache_path(root / "sub", base)
    folder.mkdir(parents=True)
    other = tmp_path / "cache" / "someone_else"  # (another package's caches in the same directory)
    other.mkdir()
    (other / "f.nbi").write_bytes(b"theirs")
    cached = folder / "b.f-1.py311.nbi"
    cached.write_bytes(b"old")
    refresh_kernel_cache(root, base)
    assert not cached.exists() and (cache_path(root, base) / STAMP).is_file()
    cached.write_bytes(b"new")
    refresh_kernel_cache(root, base)
    assert cached.exists()
    (root / "a.py").write_text("x = 3\n")
    refresh_kernel_cache(root, base)
    assert not cached.exists() and (other / "f.nbi").read_bytes() == b"theirs"


def test_the_shared_temporary_cache_is_refused_if_someone_else_could_plant_code(tmp_path, monkeypatch):
    import gdmesh._kernel_cache as kc

    monkeypatch.setenv("XDG_CACHE_HOME", "relative/is/ignored")
    monkeypatch.setenv("HOME", str(tmp_path / "no" / "home"))
    monkeypatch.setattr(kc, "_writable", lambda folder: str(tmp_path) in str(folder) and "home" not in str(folder))
    monkeypatch.setattr(kc.tempfile, "gettempdir", lambda: str(tmp_path))
    shared = tmp_path / f"gdmesh-{os.getuid()}"
    shared.mkdir(mode=0o777)
    shared.chmod(0o777)  # (world-writable: planted)
    chosen = kc._fallback_dir()
    assert chosen is not None and Path(chosen) != shared and Path(chosen).parent == tmp_path
    shared.chmod(0o700)
    assert Path(kc._fallback_dir()) == shared


# ---------------------------------------------------------------- -v and -q after the subcommand


def _run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], prog_name="gdmesh")


def test_verbosity_after_the_subcommand_means_the_same():
    touching = SAMPLES / "touching.csv"
    before, after = _run("-v", "info", touching), _run("info", "-v", touching)
    assert before.exit_code == after.exit_code == 0
    assert before.stderr == after.stderr and "touching pair(s)" in after.stderr
    assert _run("info", touching).stderr == ""
    assert _run("info", "-vv", touching).stderr.count("gdmesh: ") == _run("-vv", "info", touching).stderr.count(
        "gdmesh: ") >= 2  # (debug: the read too)
    quiet = _run("generate", "-n", "3", "--radius", "0.05", "--box", "0,0,1,1", "--seed", "1", "-o", "-", "-q")
    assert quiet.exit_code == 0 and quiet.stderr == "" and quiet.stdout.startswith("# box:")
    assert _run("-v", "info", "-q", touching).stderr == ""  # (they add up: -v then -q is the default)
    assert "-v, --verbose" in _run("mesh", "--help").stdout
