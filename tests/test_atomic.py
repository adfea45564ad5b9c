import contextlib
import errno
import os
import resource
import stat
import subprocess
import sys

import pytest

from mmocap import atomic
from mmocap.errors import MmocapError


def test_a_failed_write_leaves_neither_the_file_nor_a_temporary(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed mid-write")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_written_files_get_the_usual_permissions(tmp_path):
    target = tmp_path / "run.json"
    atomic.write_text(target, "{}\n")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~mask


@contextlib.contextmanager
def file_size_limit(size: int):
    """Writes past ``size`` bytes fail with EFBIG in this process, as on a full disk (Python ignores SIGXFSZ)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (size, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def dead_pid() -> int:
    """The id of a process that has exited."""
    child = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return int(child.stdout)


def test_a_full_disk_is_one_error_naming_the_file_and_leaves_the_old_file(tmp_path):
    target = tmp_path / "poses.csv"
    target.write_text("old\n")
    with file_size_limit(1000), pytest.raises(MmocapError) as info:
        atomic.write_text(target, "x" * 5000)
    assert str(info.value) == f"{target}: cannot write: File too large"
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["poses.csv"]


class FullDisk:
    """A file opened for writing whose every write fails with ENOSPC (monkeypatched in as ``open``)."""

    def __init__(self, path, mode="r", *args, **kwargs):
        self.handle = open(path, mode, *args, **kwargs)

    def write(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.handle.close()


def test_enospc_from_the_low_level_write_is_named(tmp_path, monkeypatch):
    monkeypatch.setattr(atomic, "open", FullDisk, raising=False)
    target = tmp_path / "run.json"
    with pytest.raises(MmocapError) as info:
        atomic.write_bytes(target, b"{}")
    assert str(info.value) == f"{target}: cannot write: No space left on device"
    assert list(tmp_path.iterdir()) == []


def test_a_path_below_a_regular_file(tmp_path):
    (tmp_path / "notes.txt").write_text("mine\n")
    target = tmp_path / "notes.txt" / "out" / "motion.trc"
    with pytest.raises(MmocapError) as info:
        atomic.write_text(target, "x")
    assert str(info.value) == f"{target}: {tmp_path / 'notes.txt'} is a file, not a folder"
    with pytest.raises(MmocapError, match="is a file, not a folder"):
        atomic.make_folder(tmp_path / "notes.txt" / "masks", source="--out")
    assert (tmp_path / "notes.txt").read_text() == "mine\n"


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full here")
def test_a_device_or_a_folder_is_not_replaced(tmp_path):
    with pytest.raises(MmocapError, match="not a regular file"):
        atomic.write_text("/dev/full", "x")
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    with pytest.raises(MmocapError, match="is a folder"):
        atomic.write_text(tmp_path, "x")


def test_temporaries_of_dead_processes_are_removed_at_the_next_write(tmp_path):
    dead, alive = dead_pid(), os.getppid()
    stale = [tmp_path / f".fitness.{dead}.abcd1234.tmp.png", tmp_path / ".poses.k2j3h4g5.tmp.csv"]
    live = tmp_path / f".errors.{alive}.abcd1234.tmp.csv"
    for path in [*stale, live]:
        path.write_text("half")
    atomic.write_text(tmp_path / "run.json", "{}\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "run.json"])
    assert atomic.is_temporary(live.name) and not atomic.is_temporary("run.json")


def test_stale_temporary_folders_are_removed(tmp_path):
    stale = tmp_path / f".S1_Walking_1.{dead_pid()}.abcd1234"
    other = tmp_path / ".S1_Walking_10.abcd1234"
    for folder in (stale, other):
        (folder / "S1").mkdir(parents=True)
    with atomic.temporary_folder(tmp_path, "S1_Walking_1") as tmp:
        assert tmp.is_dir() and tmp.name.startswith(f".S1_Walking_1.{os.getpid()}.")
    assert sorted(p.name for p in tmp_path.iterdir()) == [other.name]


def test_files_written_together_appear_together(tmp_path):
    first, second = tmp_path / "intri.yml", tmp_path / "extri.yml"
    with file_size_limit(1000), pytest.raises(MmocapError, match="extri.yml"):
        atomic.write_files({first: "a" * 10, second: "b" * 5000})
    assert list(tmp_path.iterdir()) == []
    atomic.write_files({first: "a", second: "b"})
    assert (first.read_text(), second.read_text()) == ("a", "b")


def test_appending_on_a_full_disk_names_the_file(tmp_path):
    target = tmp_path / "poses.csv"
    target.write_text("frame,fitness\n")
    with file_size_limit(100), pytest.raises(MmocapError) as info:
        with atomic.open_append(target) as rows:
            for frame in range(100):
                rows.write(f"{frame},0.5\n")
    assert str(info.value) == f"{target}: cannot write: File too large"
    assert target.read_text().startswith("frame,fitness\n0,0.5\n")
    with pytest.raises(OSError), atomic.open_append(target):
        raise FileNotFoundError("another file's error is not blamed on this one")


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES, errno.EIO])
def test_a_read_only_or_failing_folder_is_named(tmp_path, monkeypatch, code):
    # Tests run as root, where chmod does not stop writes: the refusal is simulated where the file is made.
    def refuse(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(atomic.tempfile, "mkstemp", refuse)
    target = tmp_path / "report.md"
    with pytest.raises(MmocapError) as info:
        atomic.write_text(target, "# report\n")
    assert str(info.value) == f"{target}: cannot write: {os.strerror(code)}"
    assert not target.exists()


# -- outputs that cannot be written, said for what they are ------------------------------------------


def test_a_symlink_loop_or_a_dangling_link_is_named_for_what_it_is(tmp_path):
    (tmp_path / "loop1").symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(tmp_path / "loop1")
    (tmp_path / "dangling").symlink_to(tmp_path / "gone")
    loop, dangling = tmp_path / "loop1", tmp_path / "dangling"
    with pytest.raises(MmocapError, match=r"^.*loop1: is a symbolic link that leads back to itself \(a loop\)$"):
        atomic.write_text(loop, "x")
    with pytest.raises(MmocapError, match=rf"^{loop / 'motion.trc'}: {loop} is a symbolic link that leads back to itself"):
        atomic.write_text(loop / "motion.trc", "x")
    with pytest.raises(MmocapError, match=rf"^{dangling}: is a symbolic link to {tmp_path / 'gone'}, which does not exist$"):
        atomic.write_text(dangling, "x")
    with pytest.raises(MmocapError, match=rf"^--out: {dangling} is a symbolic link to .*gone, which does not exist$"):
        atomic.make_folder(dangling / "render", source="--out")
    with pytest.raises(MmocapError, match=r"^--out: .*loop1 is a symbolic link that leads back to itself"):
        atomic.make_folder(loop, source="--out")
    assert not (tmp_path / "gone").exists()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full here")
def test_a_device_is_called_a_device(tmp_path):
    with pytest.raises(MmocapError, match=r"^/dev/full: is not a regular file \(a device\); give a file path$"):
        atomic.check_target("/dev/full")
    with pytest.raises(MmocapError, match=r"^--out: /dev/full is a device, not a folder$"):
        atomic.make_folder("/dev/full", source="--out")
    with pytest.raises(MmocapError, match=r"^/dev/full/motion.trc: /dev/full is a device, not a folder$"):
        atomic.write_text("/dev/full/motion.trc", "x")


def test_a_read_only_file_is_reported_not_replaced(tmp_path):
    runs = tmp_path / "runs.csv"
    runs.write_text("kept\n")
    runs.chmod(0o444)  # root could write it anyway: the mode says the user wants it kept
    with pytest.raises(MmocapError, match=r"runs.csv: is read-only, so it is not replaced; make it writable or write elsewhere$"):
        atomic.write_text(runs, "new\n")
    assert runs.read_text() == "kept\n" and sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]
    runs.chmod(0o644)
    atomic.write_text(runs, "new\n")
    assert runs.read_text() == "new\n"


@pytest.mark.parametrize("name", ["motion\n.trc", "a\rb.trc", "tab\there.trc", "bell\x07.trc"])
def test_a_control_character_in_an_output_name_is_refused_on_one_line(tmp_path, name):
    with pytest.raises(MmocapError) as info:
        atomic.write_text(tmp_path / name, "x")
    char = next(c for c in name if not c.isprintable())
    assert str(info.value).endswith(f"the path holds a control character ({char!r}); give a name without one")
    assert "\n" not in str(info.value) and "\r" not in str(info.value)  # the one line stays one line
    with pytest.raises(MmocapError, match="holds a control character"):
        atomic.make_folder(tmp_path / name, source="--out")
    assert list(tmp_path.iterdir()) == []


def test_an_empty_output_option_is_not_the_current_folder():
    with pytest.raises(MmocapError, match=r"^--out: is empty; give a file or folder \('.' is the current folder\)$"):
        atomic.output_path("", "--out")
    with pytest.raises(MmocapError, match=r"^--out: is empty"):
        atomic.output_path("  ", "--out")
    with pytest.raises(MmocapError, match=r"^--out: the path holds a control character \('\\n'\)"):
        atomic.output_path("x\n.trc", "--out")
    assert atomic.output_path("run/x.trc", "--out") == atomic.Path("run/x.trc")


def test_an_output_may_not_replace_a_file_the_command_reads(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    poses = run / "poses.csv"
    poses.write_text("frame\n")
    (tmp_path / "alias.csv").symlink_to(poses)
    os.link(poses, tmp_path / "hard.csv")
    sequence = tmp_path / "sequence"
    sequence.mkdir()
    for output in (poses, run / "." / "poses.csv", tmp_path / "alias.csv", tmp_path / "hard.csv"):
        with pytest.raises(MmocapError, match=rf"is {poses}, which this command reads; write the output elsewhere$"):
            atomic.check_not_input(output, [poses, sequence], source="--out")
    with pytest.raises(MmocapError, match=rf"^--out: lies in {sequence}, which this command reads"):
        atomic.check_not_input(sequence / "S1" / "motion.trc", [poses, sequence], source="--out")
    assert atomic.check_not_input(run / "motion.trc", [poses, sequence]) == run / "motion.trc"
    assert poses.read_text() == "frame\n"
