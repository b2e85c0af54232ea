import os

import pytest

from gear_twin.staging import check_writable, staged_dir
from gear.errors import InputError


def test_staged_dir_moves_into_place(tmp_path):
    out = tmp_path / "a" / "asset"
    with staged_dir(str(out)) as tmp:
        open(os.path.join(tmp, "x.txt"), "w").write("1")
        assert not out.exists()
    assert (out / "x.txt").read_text() == "1"
    assert [p for p in os.listdir(tmp_path / "a") if p.startswith(".")] == []


def test_interrupt_leaves_nothing_and_keeps_existing(tmp_path):
    out = tmp_path / "asset"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with staged_dir(str(out), overwrite=True) as tmp:
            open(os.path.join(tmp, "half.txt"), "w").write("half")
            raise KeyboardInterrupt
    assert sorted(os.listdir(tmp_path)) == ["asset"]
    assert sorted(os.listdir(out)) == ["old.txt"]


def test_existing_nonempty_needs_overwrite(tmp_path):
    out = tmp_path / "asset"
    out.mkdir()
    (out / "f").write_text("x")
    with pytest.raises(InputError, match="--overwrite"):
        check_writable(str(out), overwrite=False)
    with staged_dir(str(out), overwrite=True) as tmp:
        open(os.path.join(tmp, "new"), "w").write("n")
    assert sorted(os.listdir(out)) == ["new"]


def test_unwritable_parent(tmp_path):
    # /proc refuses new folders even for root; a parent that is a file is never writable
    with pytest.raises(InputError, match="cannot write"):
        check_writable("/proc/gear-twin-test/asset", overwrite=False)
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="cannot write"):
        check_writable(str(f / "asset"), overwrite=False)


def test_output_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        check_writable(str(f), overwrite=True)
