"""``frontier4d demo``: one episode drawn and summarised, for a frontier policy and for the local-view CNN."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from frontier4d import cli


@pytest.mark.parametrize("policy", ["greedy", "cnn"])
def test_demo_writes_the_figure_and_the_summary(tmp_path: Path, capsys, policy: str) -> None:
    # cnn acts on its own environment (LocalExplore-v0), as in `frontier4d evaluate`
    out = tmp_path / policy
    assert cli.main(["demo", "--map", "generated:0:small", "--policy", policy, "--out", str(out)]) == 0
    summary = json.loads((out / "episode.json").read_text())
    assert summary["policy"] == policy and summary["explored_ratio"] >= 0.95
    assert summary["path_at_95_m"] > 0 and (out / "exploration.png").stat().st_size > 0
    assert json.loads(capsys.readouterr().out.splitlines()[0]) == summary


def test_demo_takes_options_a_checkpoint_and_a_policy_module(tmp_path: Path, capsys) -> None:
    from frontier4d.policies import dgcnn

    module = tmp_path / "my_policies.py"
    module.write_text(
        "from frontier4d.policies import register_policy\n"
        "from frontier4d.policies.classic import GreedyPolicy\n"
        "@register_policy('mine')\n"
        "def make_mine():\n"
        "    return GreedyPolicy()\n"
    )
    out = tmp_path / "mine"
    args = ["demo", "--map", "generated:0:small", "--out", str(out)]
    assert cli.main([*args, "--policy", "mine", "--policy-module", str(module)]) == 0
    assert json.loads((out / "episode.json").read_text())["policy"] == "mine"
    capsys.readouterr()
    args = [*args, "--policy", "tour", "--option", "tour.discount=0.5"]
    assert cli.main(args) == 0
    assert json.loads((out / "episode.json").read_text())["policy_kwargs"] == {"discount": 0.5}
    capsys.readouterr()
    ckpt = str(dgcnn.SHIPPED_WEIGHTS)
    assert cli.main(["demo", "--map", "generated:0:small", "--out", str(out), "--checkpoint", ckpt]) == 0
    assert json.loads((out / "episode.json").read_text())["policy_kwargs"] == {"checkpoint": ckpt}


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--policy", "nope", "--option", "nope.k=1"], "unknown policy 'nope'"),
        (["--policy", "tour", "--option", "tour.nope=1"], "policy 'tour' has no option 'nope'"),
        (["--policy", "greedy", "--checkpoint", "w.safetensors"], "none of greedy takes a checkpoint"),
        (["--policy-module", "no_such_module_xyz"], "policy module no_such_module_xyz"),
        (["--policy", "greedy", "--option", "tour.k=3"], "policy 'tour' is not --policy greedy"),
        (["--policy", "greedy", "--checkpoint", "dgcnn=w.safetensors"], "'dgcnn' is not --policy greedy"),
    ],
)
def test_demo_bad_policy_arguments_are_one_line_errors(tmp_path: Path, capsys, extra, message) -> None:
    out = tmp_path / "o"
    assert cli.main(["demo", "--map", "generated:0:small", "--out", str(out), *extra]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_two_policy_files_of_one_name_are_two_modules(tmp_path: Path) -> None:
    from frontier4d.policies import available_policies
    from frontier4d.policies.registry import import_policy_module

    for sub, policy in (("a", "same_stem_a"), ("b", "same_stem_b")):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "policies.py").write_text(
            "from frontier4d.policies import register_policy\n"
            "from frontier4d.policies.classic import GreedyPolicy\n"
            f"register_policy({policy!r})(lambda: GreedyPolicy())\n"
        )
        import_policy_module(str(tmp_path / sub / "policies.py"))
    assert {"same_stem_a", "same_stem_b"} <= set(available_policies())


def test_a_policy_name_taken_by_another_module_warns() -> None:
    from frontier4d.errors import Frontier4DWarning
    from frontier4d.policies import register_policy
    from frontier4d.policies.classic import GreedyPolicy

    def first():
        return GreedyPolicy()

    def second():
        return GreedyPolicy()

    register_policy("taken_twice_test")(first)
    register_policy("taken_twice_test")(first)  # the same factory again (a re-import): silent
    with pytest.warns(
        Frontier4DWarning, match="policy 'taken_twice_test' of .*first is replaced by .*second"
    ):
        register_policy("taken_twice_test")(second)
