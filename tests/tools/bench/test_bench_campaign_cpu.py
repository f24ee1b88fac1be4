"""``rig bench --campaign``'s CPU ratios (rig/tools/bench/campaign_cpu.py): the robustness campaign's cut, each level
measured on real (short) runs, their interleaving and ratios, and the report for given figures. Speed is never
judged here."""

from __future__ import annotations

import yaml

from rig.batch.campaign.sweep import load_campaign
from rig.tools.bench import campaign_cpu


def test_the_cut_is_the_robustness_campaign_with_fewer_plants_one_seed_one_controller(tmp_path):
    f = campaign_cpu.cut_campaign(tmp_path, "baseline", n_plants=3)
    spec = yaml.safe_load(f.read_text())
    assert spec["controllers"] == ["baseline"] and spec["seeds"] == [1] and spec["sweep"]["lhs"]["n"] == 3
    c = load_campaign(f)
    assert len(c.tasks) == 3 and {t["profile"] for t in c.tasks} == {"sine_025hz"}


def test_each_level_is_the_cpu_of_a_real_run(tmp_path):
    f = campaign_cpu.cut_campaign(tmp_path, "baseline", n_plants=1)
    spec = yaml.safe_load(f.read_text())
    spec["overrides"] = ["duration_s=1", "metrics.window_s=0.5"]
    f.write_text(yaml.safe_dump(spec))
    (task,) = load_campaign(f).tasks
    assert 0 < campaign_cpu.kernels_cpu_s(task) < campaign_cpu.run_point_cpu_s(task) + 1.0
    cpu, wall = campaign_cpu.command_cpu_s(f, tmp_path / "o")
    assert cpu > 0 and wall > 0 and (tmp_path / "o" / "campaign.parquet").is_file()


def test_the_levels_are_interleaved_and_the_ratios_are_of_medians(monkeypatch):
    calls = []
    monkeypatch.setattr(campaign_cpu, "kernels_cpu_s", lambda t: calls.append("k") or 1.0)
    monkeypatch.setattr(campaign_cpu, "run_point_cpu_s", lambda t: calls.append("p") or 1.25)
    cmd = iter([(4.0, 9.0), (8.0, 7.0), (3.0, 9.0), (7.0, 6.0)])
    monkeypatch.setattr(campaign_cpu, "command_cpu_s", lambda f, o, *x: calls.append(("c", *x)) or next(cmd))
    monkeypatch.setattr("rig.batch.campaign.worker.load_kernels", lambda c, b: None)
    r = campaign_cpu.cpu_ratios(repeats=2, quiet=True, controllers=("baseline",), n_plants=2)
    assert calls == ["k", "p", "k", "p", ("c",), ("c", "--workers", "2")] * 2
    x = r["by_controller"]["baseline"]
    assert (x["kernels_cpu_s"], x["per_run_cpu_s"], x["command_cpu_s"], x["cluster_cpu_s"]) == (2.0, 2.5, 3.5, 7.5)
    assert (x["per_run_over_kernels"], x["command_over_kernels"], x["cluster_over_kernels"]) == (1.25, 1.75, 3.75)
    assert x["command_wall_s"] == 9.0 and x["cluster_wall_s"] == 6.5


def test_the_report_gives_each_level_and_its_ratio():
    r = {
        "runs": 24,
        "repeats": 3,
        "by_controller": {
            "arnnc": {
                "kernels_cpu_s": 5.8, "per_run_cpu_s": 6.79, "command_cpu_s": 10.07, "cluster_cpu_s": 16.05,
                "command_wall_s": 10.0, "cluster_wall_s": 10.4, "per_run_over_kernels": 1.1707,
                "command_over_kernels": 1.7362, "cluster_over_kernels": 2.7672,
            }
        },
    }  # fmt: skip
    assert campaign_cpu.format_cpu_ratios(r).splitlines() == [
        "campaign CPU, the robustness campaign cut to 24 plants × 1 seed (sine_025hz 40 s, keep metrics), medians of "
        "3 interleaved repeats; CPU-s and ratio to the kernels' CPU:",
        "  arnnc: kernels 5.80 CPU-s (242 ms/run)",
        "    per-run path (run_point)         6.79 CPU-s   1.17×",
        "    whole command (where it chose)  10.07 CPU-s   1.74×  (10.0 s wall)",
        "    whole command, --workers 2      16.05 CPU-s   2.77×  (10.4 s wall)",
    ]
