"""``frontier4d evaluate``: bad arguments are one clear line; --checkpoint routing."""

from __future__ import annotations

import pytest

from frontier4d.cli import main, run_args
from frontier4d.errors import ConfigError
from frontier4d.overrides import option_value


def _err(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--trials", "0"], "trials must be an integer >= 1"),
        (["--workers", "0"], "workers must be an integer >= 1"),
        (["--seed", "-1"], "seed must be"),
        (["--max-decisions", "0"], "--max-decisions must be >= 1"),
        (["--max-points", "0"], "--max-points must be >= 1"),
        (["--policies", ","], "no policy given"),
    ],
)
def test_bad_numbers_are_one_line(tmp_path, capsys, extra, needle):
    rc, err = _err(
        capsys,
        [
            "evaluate",
            "--maps",
            "generated:0",
            "--policies",
            "greedy",
            "--trials",
            "1",
            "--out",
            str(tmp_path / "o"),
            "--no-progress",
            *extra,
        ],
    )
    assert rc == 1 and len(err) == 1 and needle in err[0] and err[0].startswith("frontier4d: error:")
    assert not (tmp_path / "o").exists()


def test_unknown_policy_is_one_line(tmp_path, capsys):
    rc, err = _err(
        capsys,
        [
            "evaluate",
            "--maps",
            "generated:0",
            "--policies",
            "greedy,nope",
            "--trials",
            "1",
            "--out",
            str(tmp_path / "o"),
            "--no-progress",
        ],
    )
    assert rc == 1 and len(err) == 1 and "unknown policy 'nope'" in err[0]


def test_missing_map_is_one_line(tmp_path, capsys):
    rc, err = _err(
        capsys,
        [
            "evaluate",
            "--maps",
            str(tmp_path / "nothere.png"),
            "--policies",
            "greedy",
            "--trials",
            "1",
            "--out",
            str(tmp_path / "o"),
            "--no-progress",
        ],
    )
    assert rc == 1 and len(err) == 1 and "nothere.png" in err[0]


def test_checkpoint_routing(monkeypatch):
    monkeypatch.setattr(run_args, "_accepts_checkpoint", lambda name: name in ("dgcnn", "weight"))
    assert run_args.checkpoint_kwargs(["greedy", "dgcnn"], ["q.pt"]) == {"dgcnn": {"checkpoint": "q.pt"}}
    # one file cannot be the weights of two learned policies: the policy must be named
    with pytest.raises(ConfigError, match="dgcnn, weight each take a checkpoint; .* --checkpoint dgcnn=q.pt"):
        run_args.checkpoint_kwargs(["greedy", "dgcnn", "weight"], ["q.pt"])
    with pytest.raises(ConfigError, match="--checkpoint given twice for policy 'dgcnn'"):
        run_args.checkpoint_kwargs(["dgcnn", "weight"], ["dgcnn=a.pt", "dgcnn=b.pt"])
    assert run_args.checkpoint_kwargs(["dgcnn", "weight"], ["weight=w.pt", "dgcnn=d.pt"]) == {
        "dgcnn": {"checkpoint": "d.pt"},
        "weight": {"checkpoint": "w.pt"},
    }
    with pytest.raises(ConfigError, match="none of greedy"):
        run_args.checkpoint_kwargs(["greedy"], ["q.pt"])
    with pytest.raises(ConfigError, match="'cnn' is not among"):
        run_args.checkpoint_kwargs(["dgcnn"], ["cnn=c.pt"])
    assert run_args.checkpoint_kwargs(["greedy"], []) == {}


def test_real_greedy_does_not_claim_a_checkpoint():
    assert not run_args._accepts_checkpoint("greedy")
    assert not run_args._accepts_checkpoint("no-such-policy")


def test_max_points_reaches_the_env(tmp_path, capsys):
    """A too-small N_max is recorded as an error row naming the limit (never a silent crop)."""
    from frontier4d.cli import main
    from frontier4d.evaluation import read_episodes

    out = tmp_path / "ev"
    rc = main(
        [
            "evaluate",
            "--maps",
            "generated:1:small",
            "--policies",
            "greedy",
            "--trials",
            "1",
            "--max-points",
            "10",
            "--no-progress",
            "--no-figures",
            "--out",
            str(out),
        ]
    )
    (row,) = read_episodes(out / "episodes.csv")
    assert row["success"] == "0" and "max_points=10" in row["error"]
    # every episode failed: the table is written, and the command fails naming the error
    assert rc == 1 and "1 of 1 episodes ended in an error" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("option", "needle"),
    [
        ("tour.discount=abc", "TourConfig.discount must be a float"),
        (
            "tour.bogus=1",
            "has no option 'bogus' (its options: commit_m, commit_radius_m, discount, hidden_min_cells, k, "
            "min_cells, pocket_erode_cells, pocket_min_cells, sparse_frac, sparse_max_cells, "
            "sparse_radius_cells, split_m)",
        ),
        ("tour.config=1", "has no option 'config'"),
        ("greedy.x=1", "policy 'greedy' is not among --policies tour"),
        ("tour=1", "expected POLICY.NAME=VALUE"),
        ("tour.discount=2.0", "tour discount must be in [0, 1]"),
    ],
)
def test_bad_policy_option_is_one_line(tmp_path, capsys, option, needle):
    argv = ["evaluate", "--maps", "generated:0:small", "--policies", "tour", "--trials", "1"]
    rc, err = _err(capsys, [*argv, "--out", str(tmp_path / "o"), "--no-progress", "--option", option])
    assert rc == 1 and len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "o").exists()


def test_policy_option_reaches_the_policy_and_is_recorded(tmp_path, capsys):
    import json

    from frontier4d.evaluation import read_episodes

    rows = {}
    # one stop, no size filter: a tour that looks no further than the nearest group
    as_greedy = ["--option", "tour.min_cells=0", "--option", "tour.k=1"]
    for name, opts in (("plain", []), ("greedyish", as_greedy)):
        out = tmp_path / name
        argv = ["evaluate", "--maps", "generated:2:small", "--policies", "tour,greedy", "--trials", "1"]
        assert main([*argv, "--out", str(out), "--no-progress", "--no-figures", *opts]) == 0
        rows[name] = {r["policy"]: r["path_length_m"] for r in read_episodes(out / "episodes.csv")}
    run = json.loads((tmp_path / "greedyish" / "run.json").read_text())
    assert run["policy_kwargs"]["tour"] == {"min_cells": 0, "k": 1}
    assert rows["greedyish"]["tour"] != rows["plain"]["tour"]  # the options reached the tour ...
    assert rows["greedyish"]["greedy"] == rows["plain"]["greedy"]  # ... and only the tour
    # resuming the folder with other options is refused
    argv = ["evaluate", "--maps", "generated:2:small", "--policies", "tour", "--trials", "1", "--no-progress"]
    rc, err = _err(capsys, [*argv, "--out", str(tmp_path / "greedyish"), "--option", "tour.k=2"])
    assert rc == 1 and "was recorded with" in err[-1]


USER_POLICY = '''
import numpy as np

from frontier4d.policies import register_policy


@register_policy("farthest_test")
class FarthestPolicy:
    """The frontier point farthest along free space."""

    name = "farthest_test"

    def reset(self, env=None, seed=None):
        pass

    def act(self, obs):
        nf = int(obs["frontier_mask"].sum())
        return int(np.argmax(obs["points"][:nf, 3]))
'''


def test_a_policy_of_ones_own_runs_in_every_worker(tmp_path, capsys):
    """--policy-module: a .py file registering a policy is imported here and in the spawned workers,
    which give the rows of an in-process run."""
    from frontier4d.cli import main
    from frontier4d.evaluation import read_episodes

    module = tmp_path / "my_policies.py"
    module.write_text(USER_POLICY)
    rows = {}
    for workers in (1, 2):
        out = tmp_path / f"ev{workers}"
        argv = [
            "evaluate",
            "--maps",
            "generated:1:small",
            "--policies",
            "greedy,farthest_test",
            "--trials",
            "2",
        ]
        argv += ["--policy-module", str(module), "--workers", str(workers), "--out", str(out)]
        assert main([*argv, "--no-progress", "--no-figures"]) == 0, capsys.readouterr().err
        rows[workers] = sorted(
            (r["policy"], r["trial"], r["path_length_m"], r["steps"])
            for r in read_episodes(out / "episodes.csv")
        )
    assert rows[1] == rows[2] and {r[0] for r in rows[1]} == {"greedy", "farthest_test"}
    capsys.readouterr()
    (tmp_path / "broken.py").write_text("raise RuntimeError('no')\n")
    for bad, needle in (
        ("broken.py", "RuntimeError: no"),
        ("absent.py", "file not found"),
        ("no_such_mod", "No module"),
    ):
        spec = str(tmp_path / bad) if bad.endswith(".py") else bad
        argv = (
            f"evaluate --maps generated:1:small --policies greedy --policy-module {spec} --out {tmp_path}/x"
        )
        rc = main([*argv.split(), "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 1 and len(err) == 1 and "policy module" in err[0] and needle in err[0], err
    assert not (tmp_path / "x").exists()


def test_option_values_as_a_shell_user_writes_them():
    assert [option_value(v) for v in ("0.5", ".5", "+3", "05", "true", "[1, 2]", "abc")] == [
        0.5,
        0.5,
        3,
        5,
        True,
        [1, 2],
        "abc",
    ]
