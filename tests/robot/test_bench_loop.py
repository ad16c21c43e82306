"""``frontier4d bench loop``: the in-process closed loop's figures come from the loop that ran."""

from __future__ import annotations

from frontier4d.bench import loop


def test_a_loop_case_reports_what_the_robot_did():
    case = loop.run_case("generated:3:small", "greedy", "paper", 0)
    assert case["done"] and case["reason"] in ("explored", "no_reachable_frontier")
    assert case["explored"] >= 0.95
    assert case["goals"] > 0 and 0 <= case["refused"] <= case["goals"]
    assert sum(case["refused_reasons"].values()) == case["refused"]
    assert case["goals_in_obstacle"] == 0 and case["goals_in_unknown"] == 0
    assert case["path_m"] > 0


def test_the_cases_cover_the_policies_and_the_real_maps_only_with_data(monkeypatch, tmp_path):
    assert loop.cases(quick=True) == [("generated:3", "stour", "paper", 0, "coarse")]
    monkeypatch.setenv("FRONTIER4D_DATA", str(tmp_path))
    full = loop.cases()
    assert {p for _, p, _, _, _ in full} == {"stour", "dgcnn", "greedy"}
    assert all(m == "generated:3" for m, *_ in full)
    assert {(p, d) for _, p, _, _, d in full if d == "exact"} == {("stour", "exact"), ("dgcnn", "exact")}
    (tmp_path / "real_slam/brsu-c069").mkdir(parents=True)
    (tmp_path / "real_slam/brsu-c069/map.yaml").write_text("image: map.pgm\n")
    real = [c for c in loop.cases() if c[0] != "generated:3"]
    expected = {(s, p) for s in ("paper", "real_map") for p in ("greedy", "stour")}
    assert {(s, p) for _, p, s, _, _ in real} == expected
