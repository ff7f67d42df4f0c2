"""The benchmarks run (at tiny scale); their figures at real scale go in bench/README.md."""

from __future__ import annotations

import json

import pytest

from bench import (bench_api_load, bench_bookkeeping, bench_deposition, bench_overhead, bench_renewal, bench_scaling,
                   bench_sharing, bench_threads)

pytestmark = pytest.mark.slow


def test_sharing_prepares_one_specimen_per_pressure(tmp_path, redis_url):
    out = tmp_path / "sharing.json"
    result = bench_sharing.main(["--particles", "300", "--strain", "0.01", "--out", str(out)])
    assert result["state"] == "done" and result["specimens_prepared"] == 3
    assert json.loads(out.read_text())["speedup"] > 0


def test_overhead_and_bookkeeping_run(redis_url):
    result = bench_overhead.main(["--particles", "300", "--strain", "0.01", "--pairs", "1"])
    assert result["median_direct_s"] > 0 and result["median_service_s"] > 0
    result = bench_bookkeeping.main(["--cases", "20", "--repeat", "2"])
    assert result["submit_to_claim_s"] >= 0 and result["list_cases"]["p50_ms"] > 0


def test_threads_scaling_and_load_run(tmp_path, redis_url):
    assert bench_threads.main(["--particles", "300", "--cases", "2", "--strain", "0.01"])["cases_per_hour_2x1"] > 0
    rows = bench_scaling.main(["--counts", "300", "400", "--out", str(tmp_path / "s.json")])["rows"]
    assert all(r["s_per_1000_steps"] > 0 for r in rows) and (tmp_path / "s.png").exists()
    load = bench_api_load.main(["--cases", "20", "--clients", "4", "--requests", "40", "--seconds", "1"])
    assert load["get_study"]["requests"] >= 40 and load["dataset_build_s"] > 0
    assert load["get_study"].get("non_2xx", 0) == 0


def test_deposition_and_impact_scaling_run(tmp_path):
    result = bench_deposition.main(["--layer", "2", "2", "0.9", "--methods", "accelerated", "packed"])
    assert [r["method"] for r in result["rows"]] == ["accelerated", "packed"]
    assert all(abs(r["bottom_force_over_weight"] - 1) < 0.01 for r in result["rows"])
    rows = bench_scaling.main(["--kind", "impact", "--counts", "300", "--compare-load"])["rows"]
    assert rows[0]["steps"] > 0 and rows[0]["s_per_1000_steps"] > 0
    assert rows[0]["s_per_1000_steps_plain_load"] > 0 and rows[0]["plain_load_over_load_scene"] > 0
    assert rows[0]["prepare_wall_s_plain_load"] > 0


def test_renewal_bench_runs():
    # 300 grains to 3 %: about 2,400 steps, so the renewing side renews once (at 2000)
    pair = bench_renewal.main(["--particles", "300", "--strain", "0.03", "--pairs", "1"])["pairs"][0]
    assert pair["renewing"]["steps"] > 2000 and pair["once_over_renewing"] > 0
    # the renewal is exact to round-off (test_load_scene.py): 400 steps after it the stress is
    # the same (a shear force or moment lost or flipped in it would show at once)
    a, b = pair["renewing"]["final_deviatoric_stress_kpa"], pair["once"]["final_deviatoric_stress_kpa"]
    assert abs(a - b) <= 0.01 * b, pair
