"""Print the tables of ``docs/results.md`` (and the README's) from the committed result folders.

Usage, from the repository root with the venv's Python: ``python docs/results/tables.py SECTION`` where
SECTION is

- ``houseexpo4``, ``houseexpo_test37``, ``scalability_maps``, ``scalability_kth``, ``dungeon_test``, or
  any other evaluation folder under the results folder (``real_buildings/<sensor>``): one row per policy;
- ``permap:FOLDER``: the mean path (+- std) per map and policy of an evaluation folder;
- ``readme``: the README's table (``houseexpo4``: mean path per map, successes, paired ratio to greedy);
- ``overview``: the paired ratio to greedy of the main policies in every evaluation;
- ``teacher``: the shipped dgcnn paired with its teacher stour in every evaluation;
- ``oracle``: the mean path / oracle of every policy in every evaluation;
- ``timing`` (``scalability_timing/scalability.csv``), ``bench`` and ``bench-training``
  (``bench_net.json``), ``training`` (the run folders of the shipped weights), ``team``
  (``team_houseexpo4/team_summary.md``'s table).

``--root DIR`` reads another results folder (default: this file's folder). ``tables.py --update FILE.md
...`` rewrites, in place, the table after every ``<!-- table: SECTION -->`` line of those files
(``docs/results.md``, ``README.md``), so the pages follow the folders after a new run.

An evaluation's row holds: successes over all starts (``summary.csv``), the mean over the maps of the
per-map mean path, the path relative to greedy's paired by start (``frontier4d compare FOLDER --policies
... --reference greedy --json``: the mean over the maps of each map's ratio of summed paths over the
starts both finished, +- its standard error), on how many maps that ratio is below 1, and the mean path /
oracle tour over the policy's finished starts (``oracle_FOLDER/oracle_ratio.csv``, row ``ALL``).
Standard library only; it runs ``frontier4d`` (next to this Python, or on PATH) for the paired ratios.
"""

import contextlib
import csv
import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

ORDER = ("dgcnn", "stour", "ctour", "dtour", "tour", "greedy", "weight", "cost", "cnn", "random")
EVALUATIONS = ("houseexpo4", "houseexpo_test37", "scalability_maps", "scalability_kth", "dungeon_test")
TRAINING = (
    "training_dgcnn/1_dqn",
    "training_dgcnn/2_tour",
    "training_dgcnn/3_houses_and_plans",
    "training_dgcnn/4_dead_ends",
    "training_dgcnn/5_tour_channel",
    "training_dgcnn/6_ctour",
    "training_dgcnn/7_stour",
    "training_weight",
    "training_cnn",
)
"""The run folders that produced the shipped weights: the dgcnn chain in order, then weight and cnn."""


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _frontier4d() -> str:
    here = Path(sys.executable).with_name("frontier4d")
    found = str(here) if here.exists() else shutil.which("frontier4d")
    if found is None:
        sys.exit("tables.py: the frontier4d command was not found (activate the venv)")
    return found


def _paired(folder: Path, policies: list[str]) -> dict[str, dict]:
    cmd = [_frontier4d(), "compare", str(folder), "--policies", ",".join(policies), "--reference", "greedy"]
    out = subprocess.run([*cmd, "--json"], check=True, capture_output=True, text=True).stdout
    return {c["policy"]: c for c in json.loads(out)}


def _policies(rows: list[dict[str, str]]) -> list[str]:
    present = {r["policy"] for r in rows}
    return [p for p in ORDER if p in present] + sorted(present - set(ORDER))


def _print(header: list[str], rows: list[list[str]]) -> None:
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(r) + " |")


def evaluation(root: Path, name: str) -> None:
    rows = _csv(root / name / "summary.csv")
    pols = _policies(rows)
    paired = _paired(root / name, [p for p in pols if p != "greedy"])
    oracle_csv = root / f"oracle_{name}" / "oracle_ratio.csv"
    oracle = {r["policy"]: r for r in _csv(oracle_csv) if r["map"] == "ALL"} if oracle_csv.exists() else {}
    greedy_maps = sum(1 for r in rows if r["policy"] == "greedy" and r["mean_path_m"])
    out = []
    for p in pols:
        mine = [r for r in rows if r["policy"] == p]
        ok = sum(int(r["n_success"]) for r in mine)
        n = sum(int(r["n"]) for r in mine)
        means = [float(r["mean_path_m"]) for r in mine if r["mean_path_m"]]
        mean = f"{sum(means) / len(means):.1f}" if means else "—"
        if len(means) < greedy_maps:
            mean += f" ({len(means)} maps)"
        if p == "greedy":
            ratio, shorter = "1", ""
        else:
            c = paired[p]
            ratio = f"{c['mean_ratio']:.3f} (± {c['se_ratio']:.3f})" if c["se_ratio"] is not None else "—"
            if c["n_maps"] < greedy_maps:
                ratio += f", {c['n_maps']} maps"
            shorter = f"{c['maps_shorter']} of {c['n_maps']}"
        orc = f"{float(oracle[p]['mean']):.2f}" if p in oracle else "—"
        out.append([f"`{p}`", f"{ok}/{n}", mean, ratio, shorter, orc])
    header = ["policy", "reached 95%", "mean path (m)", "path / greedy's, paired", "shorter than greedy on"]
    _print([*header, "path / oracle"], out)


def permap(root: Path, name: str) -> None:
    rows = _csv(root / name / "summary.csv")
    maps = list(dict.fromkeys(r["map"] for r in rows))
    by = {(r["map"], r["policy"]): r for r in rows}
    out = []
    for p in _policies(rows):
        cells = []
        for m in maps:
            r = by.get((m, p))
            if r is None or not r["mean_path_m"]:
                cells.append("—" if r is None else f"— (0/{r['n']})")
                continue
            cell = f"{float(r['mean_path_m']):.1f}"
            if r["std_path_m"]:
                cell += f" (± {float(r['std_path_m']):.1f})"
            if r["n_success"] != r["n"]:
                cell += f", {r['n_success']}/{r['n']}"
            cells.append(cell)
        out.append([f"`{p}`", *cells])
    _print(["policy", *(f"`{m[:8]}`" for m in maps)], out)


README_ORDER = ("stour", "dgcnn", "ctour", "dtour", "tour", "greedy", "weight", "cost", "cnn", "random")


def readme(root: Path, name: str = "houseexpo4") -> None:
    rows = _csv(root / name / "summary.csv")
    maps = list(dict.fromkeys(r["map"] for r in rows))
    by = {(r["map"], r["policy"]): r for r in rows}
    pols = [p for p in README_ORDER if any(r["policy"] == p for r in rows)]
    paired = _paired(root / name, [p for p in pols if p != "greedy"])
    out = []
    for p in pols:
        cells, ok, n = [], 0, 0
        for m in maps:
            r = by[(m, p)]
            ok, n = ok + int(r["n_success"]), n + int(r["n"])
            cells.append(f"{float(r['mean_path_m']):.1f}" if r["mean_path_m"] else "—")
        ratio = "1"
        if p != "greedy":
            c = paired[p]
            ratio = f"{c['mean_ratio']:.3f} (± {c['se_ratio']:.3f})"
            if c["n_maps"] < len(maps):
                ratio += f", {c['n_maps']} maps"
        out.append([f"`{p}`", *cells, f"{ok}/{n}", ratio])
    _print(["method", *(f"`{m[:8]}`" for m in maps), "reached 95%", "path / greedy's"], out)


LABELS = {
    "houseexpo4": "4 HouseExpo test maps x 100 starts (paper protocol)",
    "houseexpo_test37": "37 HouseExpo test maps x 10",
    "scalability_maps": "2 larger HouseExpo maps x 10",
    "scalability_kth": "3 KTH campus floors x 3",
    "dungeon_test": "20 DungeonMaps x 3 (never trained on)",
}
OVERVIEW = ("dgcnn", "stour", "ctour", "dtour", "tour", "cost")


def overview(root: Path) -> None:
    out = []
    for name in EVALUATIONS:
        c = _paired(root / name, list(OVERVIEW))
        best = min(c[p]["mean_ratio"] for p in OVERVIEW)
        cells = [f"{c[p]['mean_ratio']:.3f}" for p in OVERVIEW]
        marked = zip(cells, OVERVIEW, strict=True)
        cells = [f"**{x}**" if c[p]["mean_ratio"] == best else x for x, p in marked]
        out.append([f"[{LABELS[name]}](#{name})", *cells])
    _print(["evaluation", *(f"`{p}`" for p in OVERVIEW)], out)


def teacher(root: Path) -> None:
    out = []
    for name in EVALUATIONS:
        cmd = [_frontier4d(), "compare", str(root / name), "--policies", "dgcnn", "--reference", "stour"]
        c = json.loads(subprocess.run([*cmd, "--json"], check=True, capture_output=True, text=True).stdout)[0]
        n = f"{c['n_pairs']} of {c['n_starts']}"
        ratio = f"{c['mean_ratio']:.3f} (± {c['se_ratio']:.3f})"
        out.append([LABELS[name], n, ratio, f"{c['maps_shorter']} of {c['n_maps']}"])
    _print(["evaluation", "paired starts", "dgcnn's path / stour's", "dgcnn shorter on (maps)"], out)


def oracle(root: Path) -> None:
    tables = {}
    for name in EVALUATIONS:
        rows = _csv(root / f"oracle_{name}" / "oracle_ratio.csv")
        tables[name] = {r["policy"]: r for r in rows if r["map"] == "ALL"}
    pols = [p for p in ORDER if any(p in t for t in tables.values())]
    out = []
    for p in pols:
        cells = []
        for name in EVALUATIONS:
            r = tables[name].get(p)
            cells.append(f"{float(r['mean']):.2f} ({r['n']})" if r else "—")
        out.append([f"`{p}`", *cells])
    _print(["policy", *(f"`{n}`" for n in EVALUATIONS)], out)


def timing(root: Path) -> None:
    rows = _csv(root / "scalability_timing" / "scalability.csv")
    sizes = sorted({int(r["size"]) for r in rows})
    by = {(r["policy"], int(r["size"])): r for r in rows}
    out = []
    for p in _policies(rows):
        cells = []
        for s in sizes:
            r = by.get((p, s))
            ms = (float(r["decision_ms_median"]), float(r["act_ms_median"])) if r else None
            cells.append(f"{ms[0]:.1f} ({ms[1]:.1f})" if ms else "—")
        n = {int(by[(p, s)]["decisions"]) // int(by[(p, s)]["episodes"]) for s in sizes if (p, s) in by}
        out.append([f"`{p}`", *cells, "/".join(str(d) for d in sorted(n))])
    _print(["policy", *(f"{s}x{s}" for s in sizes), "decisions per episode"], out)


def bench(root: Path) -> None:
    data = json.loads((root / "bench_net.json").read_text(encoding="utf-8"))
    out = []
    for c in data["cases"]:
        keys = ("decision_ms", "state_ms", "env_inputs_ms", "prepare_ms", "forward_ms")
        cpu = ("decision_cpu_ms", "state_cpu_ms", "env_inputs_cpu_ms", "prepare_cpu_ms", "forward_cpu_ms")
        row = [f"`{c['config']}`", str(c["n_points"]), *(f"{c[k]:.2f}" for k in keys)]
        out.append(row + [f"{c[k]:.2f}" for k in cpu] if "decision_cpu_ms" in c else row)
    head = ["case", "points", "decision (ms)", "state", "env inputs", "prepare", "forward"]
    if "decision_cpu_ms" in data["cases"][0]:
        head += ["decision CPU (ms)", "state", "env inputs", "prepare", "forward"]
    _print(head, out)


def bench_training(root: Path) -> None:
    t = json.loads((root / "bench_net.json").read_text(encoding="utf-8"))["training"]
    row = [t["device"], str(t["batch_size"]), f"{t['batched_transitions_per_s']:.0f}"]
    row += [f"{t['batch1_transitions_per_s']:.0f}", f"{t['ratio']:.2f}x"]
    _print(["device", "batch", "batched (transitions/s)", "batch-1 (transitions/s)", "ratio"], [row])


def team(root: Path) -> None:
    text = (root / "team_houseexpo4" / "team_summary.md").read_text(encoding="utf-8")
    print("\n".join(line for line in text.splitlines() if line.startswith("|")))


def training(root: Path) -> None:
    out = []
    for name in TRAINING:
        d = root / name
        cfg = json.loads((d / "config.json").read_text(encoding="utf-8"))
        lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text(encoding="utf-8").splitlines() if x]
        kind = cfg.get("kind", "train")
        if kind == "imitate":
            last = lines[-1]
            what = f"{last['iteration'] + 1} DAgger iterations, {last['samples']:,} labelled states"
            end = f"agreement {last['agreement_before']:.3f}, loss {last['loss']:.3f}"
        else:
            eps = [x for x in lines if x.get("kind") == "episode"]
            what = f"double DQN, {eps[-1]['step']:,} env steps, {eps[-1]['episode'] + 1} episodes"
            tail = [x["return"] for x in eps[-10:]]
            end = f"mean return of the last {len(tail)} episodes {sum(tail) / len(tail):.1f}"
        out.append([f"[`{name}`](results/{name}/)", what, end, f"[curve](results/{name}/learning_curve.png)"])
    _print(["run folder", "what", "last logged", "figure"], out)


SECTIONS = {
    "readme": readme,
    "overview": overview,
    "teacher": teacher,
    "oracle": oracle,
    "timing": timing,
    "bench": bench,
    "bench-training": bench_training,
    "training": training,
    "team": team,
}


MARKER = re.compile(r"^<!-- table: (\S+) -->$")


def render(root: Path, section: str) -> str:
    """One section's table as text (what ``tables.py SECTION`` prints)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        run(root, section)
    return buf.getvalue()


def update(root: Path, path: Path) -> bool:
    """Replace the table after every ``<!-- table: SECTION -->`` line of ``path``; True when it changed."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out, i = [], 0
    while i < len(lines):
        out.append(lines[i])
        m = MARKER.match(lines[i])
        i += 1
        if m:
            while i < len(lines) and lines[i].startswith("|"):
                i += 1
            out.extend(render(root, m.group(1)).rstrip("\n").splitlines())
    text = "\n".join(out) + "\n"
    changed = text != path.read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    return changed


def run(root: Path, section: str) -> None:
    if section in EVALUATIONS or (root / section / "summary.csv").is_file():
        evaluation(root, section)
    elif section.startswith("permap:"):
        permap(root, section.split(":", 1)[1])
    elif section in SECTIONS:
        SECTIONS[section](root)
    else:
        sys.exit(f"tables.py: unknown section {section!r}\n\n{__doc__}")


def main(argv: list[str]) -> None:
    root = Path(__file__).resolve().parent
    if "--root" in argv:
        i = argv.index("--root")
        root, argv = Path(argv[i + 1]), argv[:i] + argv[i + 2 :]
    if argv and argv[0] == "--update":
        for name in argv[1:]:
            print(f"{name}: {'updated' if update(root, Path(name)) else 'unchanged'}")
        return
    if len(argv) != 1:
        sys.exit(__doc__)
    run(root, argv[0])


if __name__ == "__main__":
    main(sys.argv[1:])
