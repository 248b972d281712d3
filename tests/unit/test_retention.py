"""Which old sessions go (pure part), and the files really removed."""

from __future__ import annotations

from lfd_daemon.daemon.retention import apply_retention, to_remove


def test_oldest_go_first_by_count_and_by_size_never_the_current():
    assert to_remove([10, 10, 10, 10], keep=2, max_b=1e9) == 2
    assert to_remove([10, 10, 10, 10], keep=9, max_b=25) == 2  # 20 B remain
    assert to_remove([10, 10, 10, 10], keep=9, max_b=40) == 0
    assert to_remove([10, 10, 500], keep=9, max_b=100) == 2  # the current alone is too big
    assert to_remove([5], keep=1, max_b=1) == 0


def test_apply_removes_only_old_sessions(tmp_path):
    names = ["20261201T000000Z-aaaaaa", "20261202T000000Z-bbbbbb", "20261203T000000Z-cccccc"]
    for n in names:
        (tmp_path / n).mkdir()
        (tmp_path / n / "run.rrd").write_bytes(bytes(1000))
    (tmp_path / "notes").mkdir()  # not a session: never touched
    current = tmp_path / "20261204T000000Z-dddddd"
    current.mkdir()
    removed = apply_retention(current, keep=2, max_gb=1.0)
    assert removed == [tmp_path / names[0], tmp_path / names[1]]
    assert sorted(p.name for p in tmp_path.iterdir()) == [names[2], current.name, "notes"]
