"""Output paths, for every subcommand and format, as a user expects them
(gdmesh.io.atomic): a FIFO gets the bytes and stays a FIFO, a character device
(/dev/null, /dev/full) is written through and stays a device, a symbolic link is
followed (its target replaced atomically, keeping its permission bits) and stays
a link, a dangling link creates its target, /dev/stdout and /proc/self/fd/N are
the descriptor itself (``>>`` appends), a directory is refused before any work.

Each case is checked on the file system itself (file types, modes, bytes), the
bytes against the same command's output into a plain new file. As root the
devices are private copies made with mknod (major/minor of /dev/null and
/dev/full), so that a regression can never replace the machine's own.
"""

from __future__ import annotations

import os
import socket
import stat
import subprocess
import sys
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES

from gdmesh.cli import cli
from gdmesh.errors import EXIT_BAD_INPUT, EXIT_OUTPUT

UNIT = SAMPLES / "unit_cell.csv"

# (name, arguments before -o, the output's suffix): every subcommand, every output format
CASES = [
    ("generate-csv", ["generate", "-n", "20", "--radius", "0.03", "--box", "0,0,1,1", "--seed", "1"], ".csv"),
    ("generate-json", ["generate", "-n", "20", "--radius", "0.03", "--box", "0,0,1,1", "--seed", "1"], ".json"),
    ("partition-json", ["partition", str(UNIT)], ".json"),
    ("partition-npz", ["partition", str(UNIT)], ".npz"),
    ("mesh-msh", ["mesh", str(UNIT)], ".msh"),
    ("mesh-vtu", ["mesh", str(UNIT)], ".vtu"),
    ("mesh-xdmf", ["mesh", str(UNIT)], ".xdmf"),
    ("plot-png", ["plot", str(UNIT), "--dpi", "20"], ".png"),
    ("plot-svg", ["plot", str(UNIT), "--dpi", "20"], ".svg"),
]
FORMAT = {".csv": "csv", ".json": "json", ".npz": "npz", ".msh": "msh", ".vtu": "vtu", ".xdmf": "xdmf",
          ".png": "png", ".svg": "svg"}


def params(cases):
    return [pytest.param(*c, id=c[0]) for c in cases]


ALL = params(CASES)
STREAMABLE = params([c for c in CASES if c[2] != ".xdmf"])  # (XDMF needs a file name, for its .h5)


def run(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], prog_name="gdmesh")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def with_format(args, suffix):
    """--format for the commands that take it (an output named /dev/null has no suffix)."""
    fmt = FORMAT[suffix]
    return [*args, "--format", fmt]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """name -> the bytes of each case written into a plain new file."""
    folder = tmp_path_factory.mktemp("reference")
    out = {}
    for name, args, suffix in CASES:
        path = folder / f"ref{suffix}"
        r = run(*args, "-o", path)
        assert r.exit_code == 0, r.stderr
        out[name] = path.read_bytes()
        if suffix == ".xdmf":
            out[name + ".h5"] = h5_arrays(path.with_suffix(".h5"))
    return out


def expected(reference, name, path: Path) -> bytes:
    """The reference bytes for an output at ``path`` (an .xdmf names its .h5, beside it)."""
    return reference[name].replace(b"ref.h5", path.with_suffix(".h5").name.encode())


def h5_arrays(path):
    with h5py.File(path, "r") as f:
        return {k: f["mesh"][k][()] for k in f["mesh"]}


def assert_same_h5(a, b):
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


class FifoReader:
    """A FIFO at ``path`` and a thread reading it to the end."""

    def __init__(self, path: Path):
        os.mkfifo(path)
        self.path, self.chunks = path, []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        with open(self.path, "rb", buffering=0) as f:
            while chunk := f.read(1 << 16):
                self.chunks.append(chunk)

    def data(self) -> bytes:
        try:  # a writer that never came: let the reader see an end
            os.close(os.open(self.path, os.O_WRONLY | os.O_NONBLOCK))
        except OSError:
            pass
        self.thread.join(30)
        assert not self.thread.is_alive()
        return b"".join(self.chunks)


def char_device(tmp_path: Path, name: str, real: str) -> str:
    """A character device like ``real`` (/dev/null, /dev/full): as root a private node of its
    numbers (a regression then replaces only that), else the machine's own (which a user other
    than root cannot replace)."""
    if not os.path.exists(real):
        pytest.skip(f"no {real} here")
    if os.geteuid() != 0:
        return real
    node = tmp_path / name
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.stat(real).st_rdev)
        os.close(os.open(node, os.O_WRONLY))
    except OSError as exc:  # (no CAP_MKNOD, or a nodev mount)
        pytest.skip(f"cannot make a private copy of {real} here ({exc.strerror}); not touching the real one")
    return str(node)


# ---------------------------------------------------------------- FIFOs and devices


@pytest.mark.parametrize("name,args,suffix", ALL)
def test_a_fifo_gets_the_bytes_and_stays_a_fifo(tmp_path, reference, name, args, suffix):
    fifo = tmp_path / f"pipe{suffix}"
    reader = FifoReader(fifo)
    r = run(*args, "-o", fifo)
    data = reader.data()
    assert r.exit_code == 0, r.stderr
    assert data == expected(reference, name, fifo)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    if suffix == ".xdmf":  # (its arrays beside it, in a file: HDF5 needs to seek)
        assert_same_h5(h5_arrays(fifo.with_suffix(".h5")), reference[name + ".h5"])


@pytest.mark.parametrize("name,args,suffix", STREAMABLE)
def test_dev_null_is_written_through_and_stays_a_device(tmp_path, name, args, suffix):
    null = char_device(tmp_path, "null", os.devnull)
    before = os.stat(null)
    r = run(*with_format(args, suffix), "-o", null)
    assert r.exit_code == 0, r.stderr
    after = os.stat(null)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev and after.st_ino == before.st_ino
    assert sorted(os.listdir(tmp_path)) == (["null"] if null != os.devnull else [])  # no temporary file


@pytest.mark.parametrize("name,args,suffix", STREAMABLE)
def test_dev_full_is_an_error_naming_it_and_stays_a_device(tmp_path, name, args, suffix):
    full = char_device(tmp_path, "full", "/dev/full")
    before = os.stat(full)
    r = run(*with_format(args, suffix), "-o", full)
    assert r.exit_code == EXIT_OUTPUT, r.output
    assert r.stderr == f"gdmesh: error: cannot write {full}: No space left on device\n"
    after = os.stat(full)
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino


def test_xdmf_to_a_device_is_refused_before_the_work(tmp_path):
    """Its .h5 goes beside the .xdmf: a device has no folder of its own (/dev/null.h5 in /dev)."""
    null = char_device(tmp_path, "null", os.devnull)
    r = run("mesh", UNIT, "-o", null, "--format", "xdmf")
    assert r.exit_code == EXIT_BAD_INPUT and "give a file name" in r.stderr
    assert not os.path.exists(null + ".h5") and stat.S_ISCHR(os.stat(null).st_mode)


def test_a_unix_socket_gets_the_bytes_and_stays_a_socket(tmp_path, reference):
    path = tmp_path / "sock.msh"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(str(path))
    server.listen(1)
    got = []

    def serve():
        conn, _ = server.accept()
        with conn:
            while chunk := conn.recv(1 << 16):
                got.append(chunk)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    r = run("mesh", UNIT, "-o", path)
    thread.join(30)
    server.close()
    assert r.exit_code == 0, r.stderr
    assert b"".join(got) == reference["mesh-msh"]
    assert stat.S_ISSOCK(os.lstat(path).st_mode)


# ---------------------------------------------------------------- links and regular files


@pytest.mark.parametrize("name,args,suffix", ALL)
def test_a_link_is_followed_its_target_replaced_with_its_mode(tmp_path, reference, name, args, suffix):
    data = tmp_path / "data"
    data.mkdir()
    target = data / f"real{suffix}"
    target.write_bytes(b"old contents")
    target.chmod(0o640)
    link = tmp_path / f"link{suffix}"
    link.symlink_to(target)
    r = run(*args, "-o", link)
    assert r.exit_code == 0, r.stderr
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes() == expected(reference, name, target)
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    files = {target.name} | ({target.with_suffix(".h5").name} if suffix == ".xdmf" else set())
    assert set(os.listdir(data)) == files  # no temporary file left; the .h5 beside the real .xdmf
    if suffix == ".xdmf":
        assert_same_h5(h5_arrays(target.with_suffix(".h5")), reference[name + ".h5"])


def test_an_existing_file_keeps_its_mode_directly_too(tmp_path, reference):
    out = tmp_path / "out.msh"
    out.write_text("old")
    out.chmod(0o604)
    assert run("mesh", UNIT, "-o", out).exit_code == 0
    assert out.read_bytes() == reference["mesh-msh"] and stat.S_IMODE(out.stat().st_mode) == 0o604


@pytest.mark.skipif(os.geteuid() != 0, reason="only root may give a file to another owner")
def test_an_existing_file_keeps_its_owner_and_group(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text("old")
    os.chown(out, 65534, 65534)
    assert run("generate", "-n", "5", "--radius", "0.03", "--box", "0,0,1,1", "--seed", "2", "-o", out).exit_code == 0
    st = out.stat()
    assert (st.st_uid, st.st_gid) == (65534, 65534) and out.read_text().startswith("# box:")


def test_a_dangling_link_is_followed_its_target_created(tmp_path, reference):
    """Decided: as the shell's ``>`` does, the file the link names is created; the link stays."""
    target = tmp_path / "later" / "mesh.msh"
    target.parent.mkdir()
    link = tmp_path / "link.msh"
    link.symlink_to(target)
    r = run("mesh", UNIT, "-o", link)
    assert r.exit_code == 0, r.stderr
    assert link.is_symlink() and target.read_bytes() == reference["mesh-msh"]


def test_a_dangling_link_into_a_missing_directory_is_refused_before_the_work(tmp_path, monkeypatch):
    import gdmesh.partition.build as B

    monkeypatch.setattr(B, "vertex_events", lambda *a, **k: pytest.fail("worked before refusing"))
    link = tmp_path / "link.msh"
    link.symlink_to(tmp_path / "missing" / "mesh.msh")
    r = run("mesh", UNIT, "-o", link)
    assert r.exit_code == EXIT_BAD_INPUT and "does not exist" in r.stderr and "missing" in r.stderr
    assert link.is_symlink() and not (tmp_path / "missing").exists()


@pytest.mark.parametrize("name,args,suffix", ALL)
def test_a_directory_is_refused_before_the_work(tmp_path, monkeypatch, name, args, suffix):
    import gdmesh.cli.generate as G
    import gdmesh.partition.build as B

    worked = lambda *a, **k: pytest.fail("worked before refusing")  # noqa: E731
    monkeypatch.setattr(B, "vertex_events", worked)
    monkeypatch.setattr(G, "generate", worked)
    folder = tmp_path / f"folder{suffix}"
    folder.mkdir()
    r = run(*args, "-o", folder)
    assert r.exit_code == EXIT_BAD_INPUT and "is a directory" in r.stderr and "Traceback" not in r.stderr
    assert folder.is_dir() and list(folder.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write a read-only file")
def test_a_read_only_file_is_refused_and_kept(tmp_path):
    out = tmp_path / "out.msh"
    out.write_text("keep me")
    out.chmod(0o444)
    r = run("mesh", UNIT, "-o", out)
    assert r.exit_code == EXIT_BAD_INPUT and "read-only" in r.stderr
    assert out.read_text() == "keep me"


# ---------------------------------------------------------------- descriptors, in a real process


def gdmesh(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "gdmesh", *map(str, args)], timeout=600, **kwargs)


def test_dev_stdout_is_the_descriptor_and_appends_under_append(tmp_path, reference):
    log = tmp_path / "log.msh"
    log.write_bytes(b"HEAD\n")
    with open(log, "ab") as out:
        r = gdmesh("mesh", UNIT, "-o", "/dev/stdout", "--format", "msh", stdout=out, stderr=subprocess.PIPE)
    assert r.returncode == 0, r.stderr
    assert log.read_bytes() == b"HEAD\n" + reference["mesh-msh"]
    with open(log, "ab") as out:  # (the NPZ too: written forward into the descriptor, not reopened)
        r = gdmesh("partition", UNIT, "-o", "/dev/stdout", "--format", "npz", stdout=out, stderr=subprocess.PIPE)
    assert r.returncode == 0, r.stderr
    assert log.read_bytes() == b"HEAD\n" + reference["mesh-msh"] + reference["partition-npz"]
    r = gdmesh("mesh", UNIT, "-o", "/dev/stdout", "--format", "msh", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert r.returncode == 0 and r.stdout == reference["mesh-msh"]


def test_a_closed_descriptor_is_refused_before_the_work():
    r = gdmesh("mesh", UNIT, "-o", "/dev/fd/9", "--format", "msh", capture_output=True)
    assert r.returncode == EXIT_BAD_INPUT and b"Bad file descriptor" in r.stderr and b"Traceback" not in r.stderr


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="no /proc/self/fd here")
def test_proc_self_fd_is_the_descriptor(tmp_path, reference):
    read, write = os.pipe()
    got = []
    thread = threading.Thread(target=lambda: got.append(os.fdopen(read, "rb").read()), daemon=True)
    thread.start()
    r = gdmesh("partition", UNIT, "-o", f"/proc/self/fd/{write}", "--format", "npz", pass_fds=(write,),
               stderr=subprocess.PIPE)
    os.close(write)
    thread.join(30)
    assert r.returncode == 0, r.stderr
    assert got == [reference["partition-npz"]]
