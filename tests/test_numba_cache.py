"""Stale numba caches are dropped when a source file changes (frontier4d._numba_cache)."""

from __future__ import annotations

from frontier4d._numba_cache import PACKAGE, STAMP, purge_stale_caches, sources_digest


def test_purges_only_after_a_source_change(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    cache = tmp_path / "sub" / "__pycache__"
    cache.mkdir()
    stamp = tmp_path / "__pycache__" / "stamp"

    def fake_caches():
        for name in ("b.f-1.py311.nbi", "b.f-1.py311.1.nbc"):
            (cache / name).write_bytes(b"cache")

    fake_caches()
    assert purge_stale_caches(tmp_path, stamp)  # no stamp yet: purged, stamp written
    assert not list(cache.iterdir()) and stamp.read_text().strip() == sources_digest(tmp_path)
    fake_caches()
    assert not purge_stale_caches(tmp_path, stamp)  # same sources: the caches stay
    assert len(list(cache.iterdir())) == 2
    (tmp_path / "sub" / "b.py").write_text("y = 3\n")  # a callee's file changes
    assert purge_stale_caches(tmp_path, stamp)
    assert not list(cache.iterdir())


def test_the_package_stamp_matches_its_sources() -> None:
    # importing frontier4d (the tests do) brought the stamp up to date
    assert STAMP.read_text().strip() == sources_digest(PACKAGE)
