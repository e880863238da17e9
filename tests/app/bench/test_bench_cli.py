"""The benchmark commands run end to end (tiny settings; the real figures come from `make bench`)."""

from __future__ import annotations

import json
import os
import subprocess
import sys


def bench(tmp_path, *args):
    out = tmp_path / "result.json"
    env = {**os.environ, "IRMKG_DATA_DIR": str(tmp_path / "data")}
    proc = subprocess.run([sys.executable, "-m", "app.cli", "bench", *args, "--json", str(out)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text()), proc.stdout


def test_table3_reports_every_method_in_the_design_form(tmp_path):
    result, table = bench(tmp_path, "table3", "--folds", "3", "--dim", "8", "--steps", "30", "--no-peers")
    assert result["folds"] == 3
    assert {"SI-HAKE", "RD", "DRD", "TM", "NBC", "MLN", "RULE"} <= set(result["methods"])
    for row in ("gripper", "force", "component", "all"):
        assert 0.0 <= result["methods"]["SI-HAKE"][row] <= 1.0
    assert result["methods"]["TM"]["gripper"] > result["methods"]["RD"]["gripper"]  # memory beats chance
    assert "0.957" in table  # the paper's figure is printed beside ours
    calibration = result["methods"]["SI-HAKE"]["calibration"]  # pooled over the folds, so ≈ the folds' mean
    for row in ("gripper", "force", "component"):
        assert calibration[row]["n"] == 625
        assert abs(calibration[row]["accuracy"] - result["methods"]["SI-HAKE"][row]) < 0.01
    assert "log loss" in table
    assert result["methods"]["SI-HAKE"]["train_seconds_mean"] > 0
    assert result["sihake_config"]["hake"]["dim"] == 8 and result["sihake_config"]["train"]["steps"] == 30
    headroom = result["headroom"]  # what the methods reach together, the guessing RD and DRD left out
    assert "RD" not in headroom["methods"] and {"SI-HAKE", "MLN", "RULE"} <= set(headroom["methods"])
    for row in ("gripper", "force", "component", "all"):
        best = max(result["methods"][m][row] for m in headroom["methods"])
        assert best - 0.005 <= headroom["any_right"][row] <= 1.0  # the best fold mean ≈ its pooled share
        assert len(headroom["none_right"][row]) == round(625 * (1 - headroom["any_right"][row]))
    assert "Right by at least one of" in table


def test_table3_over_objects_held_out_whole_reports_every_method_without_the_papers_figures(tmp_path):
    result, table = bench(tmp_path, "table3", "--holdout", "objects", "--folds", "10", "--only", "1", "--dim", "8",
                          "--steps", "30")
    assert result["holdout"] == "objects" and result["folds_run"] == 1
    assert {"SI-HAKE", "MLN", "RULE"} <= set(result["methods"])  # the PyKEEN peers cannot fold in: left out
    n = result["methods"]["SI-HAKE"]["calibration"]["gripper"]["n"]
    assert 20 <= n <= 150  # the tasks of a tenth of the 172 objects
    assert "never seen" in table and "0.957" not in table  # the paper's figures are for held-out tasks


def test_table3_refuses_an_unknown_holdout(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "app.cli", "bench", "table3", "--holdout", "planets"],
                          env={**os.environ, "IRMKG_DATA_DIR": str(tmp_path / "data")}, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--holdout" in proc.stderr and "tasks, objects" in proc.stderr


def test_continual_reports_the_six_metrics_for_both_methods(tmp_path):
    result, _ = bench(tmp_path, "continual", "--dim", "8", "--steps", "30")
    for method in ("SI-HAKE", "HAKE"):
        assert set(result[method]) >= {"ACC_S2_D2", "ACC_S3_D3", "ACC_S3_D2", "FWT_S3", "BWT_S3", "REM_S3"}
    assert all(s["test_triples"] > 0 for s in result["sessions"])


def test_speed_reports_the_design_keys(tmp_path):
    result, _ = bench(tmp_path, "speed", "--dim", "8", "--steps", "30")
    assert {"train_seconds", "session_seconds", "predict_known_ms_p50", "predict_foldin_ms_p50"} <= set(result)
    assert result["foldin_queries"] > 0


def test_foldin_scores_the_suite_split_by_known_and_unknown_objects(tmp_path):
    result, table = bench(tmp_path, "foldin", "--dim", "8", "--steps", "30")
    assert result["known_object"]["n"] + result["unknown_object"]["n"] == result["total"]["n"] == 158
    assert result["unknown_object"]["n"] == 23  # the suite's tasks on the 6 objects the graph does not know
    for row in ("gripper", "force", "component", "all"):
        assert 0.0 <= result["total"][row] <= 1.0
    assert result["total"]["all"] <= min(result["total"][r] for r in ("gripper", "force", "component"))
    assert len(result["wrong"]) == round((1 - result["total"]["all"]) * 158)
    for row in ("gripper", "force", "component"):
        assert result["calibration"][row]["accuracy"] == result["total"][row]
    assert "unknown_object" in table


def test_foldin_dev_set_leaves_out_the_suite(tmp_path):
    result, _ = bench(tmp_path, "foldin", "--dim", "8", "--steps", "30", "--set", "dev")
    assert result["set"] == "dev" and result["total"]["n"] == result["known_object"]["n"] > 100


def test_table3_with_no_method_left_says_so(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "app.cli", "bench", "table3", "--no-sihake", "--no-peers"],
                          env={**os.environ, "IRMKG_DATA_DIR": str(tmp_path / "data")}, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "nothing to run" in proc.stderr and "Traceback" not in proc.stderr


def test_dashboard_times_every_page_over_the_synthetic_history_it_seeds(tmp_path):
    result, table = bench(tmp_path, "dashboard", "--jobs", "300", "--tags", "7", "--runs", "1")
    history = result["history"]
    assert history["jobs"] == 300 and history["tags"] == 7
    assert 0.85 * 300 < history["outcomes"] < 300  # a few jobs are still queued, cancelled or dead
    assert set(result["pages"]) == {"outcomes", "outcomes, every try", "outcomes, one work order", "outcomes, irmkg",
                                    "demonstrations", "learning"}
    for page in result["pages"].values():
        assert page["median_ms"] > 0 and page["bytes"] > 1000
    assert "outcomes" in table and "300 jobs" in table


def test_graph_times_the_everyday_reads_on_the_seed_graph_grown_to_each_scale(tmp_path):
    result, table = bench(tmp_path, "graph", "--scales", "1,3", "--runs", "2", "--train-steps", "4")
    assert [(row["scale"], row["triples"]) for row in result["scales"]] == [(1, 4229), (3, 3 * 4229)]
    for row in result["scales"]:
        assert set(row["requests"]) == {"job on a known task", "upload check", "entity page"}
        assert all(0 < r["median_ms"] <= r["max_ms"] for r in row["requests"].values())
        learning = row["learning"]
        assert learning["steps"] == 4 and learning["first_model_ms_per_step"] > 0 and learning["session_ms_per_step"] > 0
        assert learning["version_load_seconds"] > 0
    assert "×3" in table and "12,687" in table and "ms/step" in table


def test_graph_refuses_a_scale_that_is_not_a_whole_number_of_at_least_one(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "app.cli", "bench", "graph", "--scales", "1,0"],
                          env={**os.environ, "IRMKG_DATA_DIR": str(tmp_path / "data")}, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "'1,0': give whole numbers of at least 1" in proc.stderr
