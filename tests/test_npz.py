"""The forward NPZ writer against its clients: numpy's np.load, Python's zipfile
(CRC check of every member), Info-ZIP's unzip; O_DIRECT, buffered and a stream
give the same bytes."""

import errno
import io
import os
import shutil
import stat
import subprocess
import zipfile

import numpy as np
import pytest

from gdmesh.io import npz
from gdmesh.io.npz import write_npz, write_npz_stream


def sample_arrays():
    rng = np.random.default_rng(4)
    return {"floats": rng.random((1001, 3)), "points": rng.random((77, 3, 2)), "index": rng.integers(-5, 10**6, (999, 2)),
            "empty": np.zeros((0, 3), np.int64), "flags": rng.random(13) < 0.5, "scalar": np.array(2.5),
            "text": np.array('{"ok": true}'), "names": np.array(["matrix", "fibre"]),
            "strided": rng.random((50, 4))[:, ::2], "small_ints": np.arange(7, dtype=np.int8)}


def expected(arrays):
    out = {}
    for k, v in arrays.items():
        v = np.asarray(v)
        out[k] = v.astype(np.int32) if v.dtype.kind == "i" else v
    return out


def stream_bytes(arrays):
    buf = io.BytesIO()
    write_npz_stream(buf, arrays)
    return buf.getvalue()


def test_np_load_and_zipfile_read_every_member(tmp_path):
    arrays = sample_arrays()
    write_npz(str(tmp_path / "a.npz"), arrays)
    with zipfile.ZipFile(tmp_path / "a.npz") as zf:
        assert zf.testzip() is None  # every member's CRC
        assert [i.filename for i in zf.infolist()] == [f"{k}.npy" for k in arrays]
    with np.load(tmp_path / "a.npz") as z:
        for k, want in expected(arrays).items():
            got = z[k]
            assert got.dtype == want.dtype and got.shape == want.shape and np.array_equal(got, want), k


@pytest.mark.skipif(shutil.which("unzip") is None, reason="no unzip here")
def test_unzip_checks_the_archive(tmp_path):
    write_npz(str(tmp_path / "a.npz"), sample_arrays())
    run = subprocess.run(["unzip", "-t", str(tmp_path / "a.npz")], capture_output=True, text=True)
    assert run.returncode == 0 and "No errors detected" in run.stdout


def test_direct_buffered_and_stream_give_the_same_bytes(tmp_path, monkeypatch):
    monkeypatch.setattr(npz, "_BLOCK", 8192)  # many blocks, a padded last one
    arrays = sample_arrays()
    sinks = []
    real_sink = npz._AlignedSink
    monkeypatch.setattr(npz, "_AlignedSink", lambda fd: sinks.append(1) or real_sink(fd))
    write_npz(str(tmp_path / "direct.npz"), arrays)
    if not sinks:
        pytest.skip("this file system refuses O_DIRECT (tmpfs): see the tests below")
    write_npz(str(tmp_path / "plain.npz"), arrays, direct=False)
    data = (tmp_path / "direct.npz").read_bytes()
    assert data == (tmp_path / "plain.npz").read_bytes() == stream_bytes(arrays)
    assert len(data) % 4096  # (the file was cut back after its padded last block)


needs_o_direct = pytest.mark.skipif(not hasattr(os, "O_DIRECT"), reason="no O_DIRECT here")


@needs_o_direct
def test_o_direct_refused_when_set(tmp_path, monkeypatch):
    """A file system without O_DIRECT (older tmpfs) refuses the flag: the same bytes the usual way."""
    import fcntl

    real_fcntl, refused = fcntl.fcntl, []

    def no_direct(fd, cmd, arg=0):
        if cmd == fcntl.F_SETFL and arg & os.O_DIRECT:
            refused.append(fd)
            raise OSError(errno.EINVAL, "Invalid argument")
        return real_fcntl(fd, cmd, arg)

    monkeypatch.setattr(fcntl, "fcntl", no_direct)
    write_npz(str(tmp_path / "a.npz"), sample_arrays())
    assert refused and (tmp_path / "a.npz").read_bytes() == stream_bytes(sample_arrays())


@needs_o_direct
def test_a_fifo_gets_the_plain_stream(tmp_path):
    """A FIFO is written through as a plain stream (never O_DIRECT, never cut back to a length),
    whole, to a reader that reads in short pieces."""
    import threading

    fifo = tmp_path / "a.npz"
    os.mkfifo(fifo)
    got = []

    def reader():
        with open(fifo, "rb", buffering=0) as f:
            while chunk := f.read(1000):  # (shorter than any block the writer sends)
                got.append(chunk)

    thread = threading.Thread(target=reader)
    thread.start()
    write_npz(str(fifo), sample_arrays())
    thread.join(30)
    assert b"".join(got) == stream_bytes(sample_arrays())
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_a_character_device_is_written_through():
    write_npz(os.devnull, sample_arrays())  # (O_DIRECT and the final ftruncate would refuse it)
    assert stat.S_ISCHR(os.stat(os.devnull).st_mode)


@needs_o_direct
def test_o_direct_refused_at_write(tmp_path, monkeypatch):
    """One that opens with O_DIRECT but refuses its writes: on without it, the same bytes."""
    try:
        os.close(os.open(tmp_path / "probe", os.O_WRONLY | os.O_CREAT | os.O_DIRECT))
    except OSError:
        pytest.skip("this file system refuses O_DIRECT at open (the test above)")
    import fcntl

    real_write, refused = os.write, []

    def refusing_write(fd, data):
        if fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_DIRECT:
            refused.append(len(data))
            raise OSError(errno.EINVAL, "Invalid argument")
        return real_write(fd, data)

    monkeypatch.setattr(npz.os, "write", refusing_write)
    write_npz(str(tmp_path / "a.npz"), sample_arrays())
    assert refused and (tmp_path / "a.npz").read_bytes() == stream_bytes(sample_arrays())


def test_an_index_beyond_int32_is_refused():
    with pytest.raises(ValueError, match="does not fit in int32"):
        stream_bytes({"big": np.array([0, 2**31])})


def test_same_arrays_same_bytes():
    assert stream_bytes(sample_arrays()) == stream_bytes(sample_arrays())
