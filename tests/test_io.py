"""Claims about contractive_mpc.io: a file is replaced whole or not at all; the per-case log only grows."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from contractive_mpc import plotting
from contractive_mpc.io import append_line, atomic_open, atomic_savez, atomic_write_text, save_figure


def test_a_failed_write_leaves_the_previous_file_and_no_temporary(tmp_path):
    path = tmp_path / "table.csv"
    atomic_write_text(path, "old,table\n")
    with pytest.raises(RuntimeError, match="killed"), atomic_open(path, "w") as fh:
        fh.write("new,half")
        raise RuntimeError("killed while writing")
    assert path.read_text() == "old,table\n"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"]


def test_a_successful_write_replaces_the_file_with_the_usual_permissions(tmp_path):
    path = tmp_path / "table.csv"
    atomic_write_text(path, "old\n")
    atomic_write_text(path, "new\n")
    assert path.read_text() == "new\n"
    plain = tmp_path / "plain.txt"
    plain.write_text("x")  # created the ordinary way, under the same umask
    assert stat.S_IMODE(path.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)


def test_atomic_savez_keeps_the_name_and_the_arrays(tmp_path):
    path = atomic_savez(tmp_path / "data.npz", compressed=False, a=np.arange(3), b=np.eye(2))
    assert path.name == "data.npz" and sorted(p.name for p in tmp_path.iterdir()) == ["data.npz"]
    with np.load(path) as npz:
        assert np.array_equal(npz["a"], np.arange(3)) and np.array_equal(npz["b"], np.eye(2))


def test_save_figure_writes_the_format_of_the_suffix(tmp_path):
    with plotting.style():
        fig, ax = plotting.new_figure()
        ax.plot([0, 1], [0, 1])
        png = save_figure(fig, tmp_path / "sub" / "f.png")
        svg = save_figure(fig, tmp_path / "f.svg")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:500]
    assert sorted(os.listdir(tmp_path / "sub")) == ["f.png"]


def test_append_line_adds_one_line_each_time_and_refuses_several(tmp_path):
    path = tmp_path / "cases.jsonl"
    append_line(path, '{"a": 1}')
    append_line(path, '{"a": 2}')
    assert path.read_text() == '{"a": 1}\n{"a": 2}\n'
    with pytest.raises(ValueError, match="single line"):
        append_line(path, "one\ntwo")
    assert path.read_text().count("\n") == 2
