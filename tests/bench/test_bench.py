"""The benchmarks run (at tiny scale); their figures at real scale go in bench/README.md."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from validation import claims

ROOT = Path(__file__).resolve().parents[2]


class Bench:
    """A benchmark run as its users run it, ``python -m bench.<name> ARGS --out FILE``, its record read
    back: the suite imports no benchmark code."""

    def __init__(self, name: str):
        self.name = name

    def main(self, argv: list[str]) -> dict:
        argv = list(argv)
        with tempfile.TemporaryDirectory() as tmp:
            if "--out" not in argv:
                argv += ["--out", str(Path(tmp) / "record.json")]
            out = Path(argv[argv.index("--out") + 1])
            run = subprocess.run([sys.executable, "-m", f"bench.{self.name}", *argv], cwd=ROOT,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            assert run.returncode == 0, f"bench.{self.name} {' '.join(argv)} exited {run.returncode}:\n{run.stderr[-3000:]}"
            return json.loads(out.read_text())


(bench_api_load, bench_bookkeeping, bench_calibration, bench_deposition, bench_instructions, bench_order_probe,
 bench_overhead, bench_pages, bench_profile, bench_renewal, bench_repeat, bench_resume, bench_scaling, bench_sharing,
 bench_threads, table2_estimate) = map(Bench, (
    "bench_api_load", "bench_bookkeeping", "bench_calibration", "bench_deposition", "bench_instructions",
    "bench_order_probe", "bench_overhead", "bench_pages", "bench_profile", "bench_renewal", "bench_repeat",
    "bench_resume", "bench_scaling", "bench_sharing", "bench_threads", "table2_estimate"))

pytestmark = pytest.mark.slow


def test_sharing_prepares_one_specimen_per_pressure(tmp_path, redis_url):
    out = tmp_path / "sharing.json"
    report = tmp_path / "report"
    result = bench_sharing.main(["--particles", "300", "--strain", "0.01", "--workers", "2", "--parallel", "2",
                                 "--out", str(out), "--report", str(report)])
    assert result["state"] == "done" and result["specimens_prepared"] == 3
    assert json.loads(out.read_text())["speedup"] > 0
    # every case measured on both sides; two at a time, the direct wall time is below the cases' sum
    assert len(result["direct_cases"]) == len(result["service_cases"]) == 6
    assert all(c["shear_steps"] > 0 for c in result["direct_cases"] + result["service_cases"])
    assert result["direct_wall_s"] < result["unshared_direct_s"]
    # the report beside it: the figure and its checks of the paper's claims
    assert (report / "fig3.png").exists() and claims.SECTION in (report / "README.md").read_text()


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


def test_pages_bench_times_every_page_and_answer():
    from devkit.browser import available

    result = bench_pages.main(["--side", "2", "--visits", "2", *([] if available() else ["--no-browser"])])
    assert result["cases"] == 4 and len(result["http"]) == 12
    assert all(0 < t["median_ms"] and 0 < t["first_ms"] for t in result["http"].values())
    if available():
        assert set(result["browser"]) == {"studies", "study", "case", "new"}
        assert all(0 < p["ready_ms"] <= p["max_ready_ms"] for p in result["browser"].values())


def test_deposition_and_impact_scaling_run(tmp_path):
    result = bench_deposition.main(["--layer", "2", "2", "0.9", "--methods", "accelerated", "packed"])
    assert [r["method"] for r in result["rows"]] == ["accelerated", "packed"]
    assert all(abs(r["bottom_force_over_weight"] - 1) < 0.01 for r in result["rows"])
    capped = bench_deposition.main(["--layer", "2", "2", "0.9", "--methods", "packed", "--max-dt-pwave", "0.5", "1"])
    assert [r["max_dt_pwave"] for r in capped["rows"]] == [0.5, 1.0]
    assert all(abs(r["bottom_force_over_weight"] - 1) < 0.01 and r["steps"] > 0 for r in capped["rows"])
    rows = bench_scaling.main(["--kind", "impact", "--counts", "300"])["rows"]
    assert rows[0]["steps"] > 0 and rows[0]["s_per_1000_steps"] > 0 and rows[0]["prepare_wall_s"] > 0


def test_renewal_bench_runs():
    # 300 grains to 3 %: about 2,400 steps, so the renewing side renews once (at 2000)
    pair = bench_renewal.main(["--particles", "300", "--strain", "0.03", "--pairs", "1"])["pairs"][0]
    assert pair["renewing"]["steps"] > 2000 and pair["once_over_renewing"] > 0
    # the renewal is exact to round-off (test_load_scene.py): 400 steps after it the stress is
    # the same (a shear force or moment lost or flipped in it would show at once)
    a, b = pair["renewing"]["final_deviatoric_stress_kpa"], pair["once"]["final_deviatoric_stress_kpa"]
    assert abs(a - b) <= 0.01 * b, pair


def test_profile_bench_accounts_for_the_wall_time():
    result = bench_profile.main(["--kind", "impact", "--layer", "2", "2", "0.9", "--duration", "0.005",
                                 "--cases", "beta_r=0", "beta_r=0.2 fine_phase_s=0.002", "--side-by-side"])
    phases = [p for c in [result["prepare"], *result["cases"]] for p in c["phases"]]
    assert [p["phase"] for p in phases] == ["prepare", "impact", "impact"]
    for p in phases:
        assert p["steps"] > 0 and p["particle_steps_per_s"] > 0
        # the engines' times and the rest add up to the phase's wall time (YADE's own timings,
        # O.timingEnabled). Which engine costs most is a figure of the paper-scale runs in
        # bench/README.md, not of this layer of a few hundred grains: here the Python impulse
        # engine and the contact loop are of a size, and a loaded machine swaps them.
        assert sum(p["share"].values()) == pytest.approx(1.0, abs=0.01)
        engines = {k: v for k, v in p["share"].items() if k not in ("other", "renewals")}
        assert {"InteractionLoop", "newton"} <= set(engines), p["share"]   # timed, so above zero
        # in_sweep_order: the grains' ids follow x at the end of the deposition and of the impact
        # (they fell and were struck without leaving that order)
        assert p["x_order"] > 0.95, p
    # the contact ledger only walks the contacts with rolling resistance, inside the
    # engine that calls it
    b0, b02 = (c["phases"][0] for c in result["cases"])
    assert b0["ms_per_step_ledger"] == 0
    assert 0 < b02["ms_per_step_ledger"] <= b02["ms_per_step_by_engine"]["grainlab_impulse"]
    # the fine time step's end is marked inside the impact: its steps and the normal ones
    # split the phase's steps and wall time
    assert "fine_steps" not in b0   # 0.1 s of fine step: longer than the case
    assert 0 < b02["fine_steps"] < b02["steps"]
    fine, after = b02["fine_steps"], b02["steps"] - b02["fine_steps"]
    split = fine * b02["ms_per_step_fine"] + after * b02["ms_per_step_after_fine"]
    assert split == pytest.approx(b02["steps"] * b02["ms_per_step"], rel=0.01)


def test_profile_compares_a_case_with_a_parameter_changed_side_by_side():
    result = bench_profile.main(["--kind", "impact", "--layer", "2", "2", "0.9", "--duration", "0.005",
                                 "--cases", "beta_r=0.2", "--compare", "impact_collider=yade",
                                 "--prepare-threads", "2", "--run-threads", "2"])
    assert [p["threads"] for p in result["prepare"]["phases"]] == [2]   # as YADE's O.numThreads says
    assert result["compare"] == {"impact_collider": "yade"}
    (case,) = result["cases"]
    (fixed,), (yade,) = case["as_is"]["phases"], case["changed"]["phases"]
    # the impact's collider: every grain's bounds enlarged by 0.1 x the smallest radius,
    # or YADE's default (half of it at most, fitted to each grain's speed over 100 steps)
    assert fixed["collider"]["targetInterv"] == 0 and yade["collider"]["targetInterv"] == 100
    assert 0 < fixed["collider"]["verletDist"] < yade["collider"]["verletDist"]
    assert fixed["steps"] > 0 and yade["steps"] > 0 and case["ms_per_step_ratio"]["impact"] > 0
    assert fixed["threads"] == yade["threads"] == 2


def test_order_probe_times_the_same_packing_in_each_order():
    result = bench_order_probe.main(["--layer", "1.5", "1.5", "0.8", "--steps", "3", "--orders", "random", "x",
                                     "--threads", "1", "2"])
    random_order, random_2, x_order, x_2 = result["rows"]
    assert [(r["order"], r["threads"]) for r in result["rows"]] == [("random", 1), ("random", 2), ("x", 1), ("x", 2)]
    assert random_order["grains"] == random_2["grains"] == x_order["grains"] == x_2["grains"] > 50   # one packing
    assert set(result["ms_per_step_by_threads"]) == {"random x1", "random x2", "x x1", "x x2"}
    for row in result["rows"]:
        assert row["contacts"] > 0 and row["ms_per_step"] > 0
        assert set(row["ms_per_step_by_engine"]) >= {"InteractionLoop", "NewtonIntegrator"}


def test_order_probe_remakes_the_contacts_in_body_order():
    result = bench_order_probe.main(["--layer", "1.5", "1.5", "0.8", "--steps", "3", "--orders", "strip",
                                     "--contacts", "collider", "sorted"])
    made, remade = result["rows"]
    assert (made["contact_order"], remade["contact_order"]) == ("collider", "sorted")
    # the same packing and contacts, only laid out again: the count is the collider's within 5 %
    assert made["grains"] == remade["grains"] and abs(remade["contacts"] - made["contacts"]) <= 0.05 * made["contacts"]
    assert set(result["ms_per_step_by_contacts"]) == {"strip collider", "strip sorted"}


def test_table2_estimate_reproduces_the_measured_cases_and_the_file_order_is_not_slower(tmp_path):
    out = tmp_path / "table2.json"
    result = table2_estimate.main(["--ends", "0.5", "1.0", "--out", str(out)])
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    # the model's steps alone come within 10 % of the three cases that ran whole (the rest: loading, writing)
    for check in result["check"].values():
        assert 0.9 * check["measured_min"] < check["steps_min"] <= check["measured_min"], check
    for row in result["estimates"]:
        # the study file's order (long cases first) never ends later than the old one, and the contact
        # loop alone is a lower bound of both
        assert row["file_order_h"] <= row["old_order_h"]
        assert row["contact_loop_only_file_order_h"] < row["file_order_h"]
        # two workers can do no better than half the machine time, plus the layer
        assert row["file_order_h"] >= row["machine_time_h"] / 2
    # --costs: the per-step costs of a paper-scale bench_profile run replace the service run's
    # (here the allocator pairs in bench/results), the fit of the fixed per-case cost stays
    costs = ROOT / "bench" / "results" / "allocator_paper.json"
    measured = table2_estimate.main(["--ends", "0.5", "1.0", "--costs", str(costs)])
    cases = {c["case"]: c["as_is"]["phases"][-1]["ms_per_step"] for c in json.loads(costs.read_text())["cases"]}
    model = by_beta(measured["model"])
    assert model[0.2]["fine_ms"] == cases["beta_r=0.2"]
    assert model[0.0]["normal_ms"] == cases["beta_r=0 fine_phase_s=0 duration_s=0.04"]
    assert measured["check"] == result["check"]
    assert model[0.2]["fine_steps_per_s"] == by_beta(result["model"])[0.2]["fine_steps_per_s"]


def by_beta(model: dict) -> dict[float, dict]:
    """The estimate's model per β_r (its record's keys are the β_r values as JSON strings)."""
    return {float(beta): m for beta, m in model.items()}


def case_minutes(m: dict[str, float], end_s: float, fine_phase_s: float = 0.1) -> float:
    """A case's minutes in the estimate's model: its steps during the fine phase (the runs' 0.1 s) and
    after it, each at its measured cost."""
    fine = m["fine_steps_per_s"] * min(end_s, fine_phase_s)
    normal = m["normal_steps_per_s"] * max(0.0, end_s - fine_phase_s)
    return (fine * m["fine_ms"] + normal * m["normal_ms"]) / 60e3


def test_table2_estimate_takes_the_ends_of_the_cases_that_ran_whole():
    # two whole paper-scale cases run by bench_profile (bench/results): their ends replace the guessed ones
    whole = ROOT / "bench" / "results" / "whole_cases_paper_b02.json"
    profile = json.loads(whole.read_text())
    guessed = table2_estimate.main(["--ends", "0.5", "1.0"])
    known = table2_estimate.main(["--ends", "0.5", "1.0", "--known-ends", str(whole)])
    assert guessed["guessed_cases"] == 5 and known["guessed_cases"] == 5 - len(profile["cases"])
    assert len(known["known_ends"]) == len(profile["cases"])
    for row_g, row_k in zip(guessed["estimates"], known["estimates"]):
        # the machine time moves by what each known case's end changes in the model, no more
        model = by_beta(known["model"])
        delta = sum(case_minutes(model[c["beta_r"]], c["end_s"])
                    - case_minutes(model[c["beta_r"]], row_g["unmeasured_cases_end_s"])
                    for c in known["known_ends"])
        assert abs(row_k["machine_time_h"] - row_g["machine_time_h"] - delta / 60) <= 0.011
    # with every whole run in bench/results each of Table 2's cases has its end: nothing is left
    # for --ends to guess, so the estimate no longer depends on it
    runs = [str(whole.parent / n) for n in ("whole_cases_paper_b02.json", "whole_cases_paper_b0.json",
                                            "whole_case_paper_test2_b02.json")]
    every = table2_estimate.main(["--ends", "0.5", "1.0", "--known-ends", *runs])
    assert every["guessed_cases"] == 0
    soon, late = ({k: v for k, v in row.items() if k != "unmeasured_cases_end_s"} for row in every["estimates"])
    assert soon == late


def test_repeat_bench_finds_each_case_repeats_directly_and_through_the_service(redis_url):
    result = bench_repeat.main(["--layer", "2", "2", "0.9", "--duration", "0.01", "--runs", "2", "--studies", "1"])
    assert [r["runs"] for r in result["direct"]] == [2, 2] and [r["runs"] for r in result["service"]] == [1, 1]
    assert all(r["distinct_results"] == 1 for r in result["direct"] + result["service"])
    assert result["service_matches_direct"]


def test_instructions_bench_counts_each_engines_work_per_contact(tmp_path):
    layer = tmp_path / "layer.yade.gz"
    bench_profile.main(["--kind", "impact", "--layer", "2", "2", "0.9", "--duration", "0.0005", "--cases", "beta_r=0",
                        "--keep", str(layer)])
    row = bench_instructions.main(["--layers", f"2x2x0.9={layer}", "--durations", "0.0005", "0.001",
                                   "--native-duration", "0.001"])["layers"][0]
    short, long = row["callgrind_runs"]
    assert 0 < short["steps"] < long["steps"]
    work = row["per_step"]
    assert work["steps"] == long["steps"] - short["steps"]
    # the step holds the engines: the contact loop and the integrator inside it, each a share of it
    assert 0 < work["contact_loop_Ir_per_step"] + work["integrator_Ir_per_step"] < work["step_Ir_per_step"]
    # a contact takes some hundreds to thousands of instructions (geometry, law), not a handful
    assert 100 < work["contact_loop_Ir_per_contact"] < 100_000
    assert row["contact_loop_ns_per_instruction"] > 0 and row["native"]["steps"] > 0


def test_resume_bench_compares_resumed_and_renewed_runs_with_the_uninterrupted_one(tmp_path):
    record = bench_resume.main(["--particles", "200", "--strain", "0.02", "--kills", "0.6", "--renewals", "201",
                                "--work", str(tmp_path / "work")])
    resumed, renewed = record["rows"]
    assert resumed["run"].startswith("resumed from 0.") and renewed["run"] == "renewed every 201"
    # each row: relative differences from the uninterrupted run, which a porosity shows small
    assert all(abs(row["final_porosity"]) < 0.05 for row in record["rows"])


def test_calibration_bench_runs_each_method_and_reports_its_median(tmp_path, redis_url):
    record = bench_calibration.main(["--particles", "200", "--strain", "0.01", "--trials", "2", "--methods",
                                     "tpe,random", "--seeds", "0", "--work", str(tmp_path / "work")])
    assert [r["method"] for r in record["runs"]] == ["tpe", "random"]
    assert all(len(r["misfit_by_trial"]) == 2 and r["best_misfit"] >= 0 for r in record["runs"])
    assert [m["method"] for m in record["medians"]] == ["tpe", "random"]
