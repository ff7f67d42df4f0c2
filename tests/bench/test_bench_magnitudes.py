"""bench_magnitudes runs at tiny scale: each change the YADE-side wrapper makes takes effect, and the
paired summary pairs variants with the base on the same layer (bench/README.md, "Table 2's magnitudes")."""

from __future__ import annotations

import pytest

from tests.bench.test_bench import Bench

bench_magnitudes = Bench("bench_magnitudes")

pytestmark = pytest.mark.slow   # as the other benchmarks' runs


def test_magnitudes_bench_pairs_each_change_with_the_base_on_the_same_layer(tmp_path):
    record = bench_magnitudes.main([str(tmp_path / "work"), "--layer", "2", "2", "0.9", "--duration", "0.005",
                                    "--seeds", "1", "--variants", "none", "projectile_no_rolling",
                                    "projectile_kn=0.5", "wall_friction", "release_gap=0.05"])
    runs = {r["variant"]: r for r in record["runs"]}
    assert len({r["layer"] for r in runs.values()}) == 1   # one layer, deposited once
    base = runs["none"]
    assert base["figures"]["max_projectile_force"] > 0
    assert runs["projectile_no_rolling"]["layer_state"]["projectile_contact_moment_law"] is False
    kn = runs["projectile_kn=0.5"]["layer_state"]["projectile_grain_kn_n_m"]
    assert abs(kn / base["layer_state"]["projectile_grain_kn_n_m"] - 0.5) < 1e-9
    assert runs["wall_friction"]["layer_state"]["changed"]["wall_friction_deg"] == 45.0
    # 5 cm more at 20 m/s: the first contact 2.5 ms later (records every <= 0.5 ms)
    later = runs["release_gap=0.05"]["figures"]["first_contact_time"] - base["figures"]["first_contact_time"]
    assert 2.0e-3 < later < 3.0e-3
    assert base["layer_state"]["inner_coordination"] is None or base["layer_state"]["coordination"] > 0
    assert set(base["layer_state"]["halves"]) == {"lower", "upper"}   # the state in each half of the depth
    paired = record["paired"]["projectile_kn=0.5"]["max_projectile_force"]
    assert paired["n"] == 1 and "paired_rel" in paired
