"""Smoke test of the graph benchmark: a quick run returns every figure and its floor, finite (no speed asserted)."""

from __future__ import annotations

import math

import pytest

from mm_bringup import bench_graph

KEYS = ("graph_latency_ms_p50", "graph_latency_ms_p99", "graph_missed_cycles_pct", "graph_late_cycles_pct",
        "graph_send_jitter_ms_p99", "graph_controller_cpu_pct", "graph_state_to_cycle_ms_p50",
        "graph_cycle_to_received_ms_p50")


def test_quick_run_returns_finite_figures() -> None:
    figures = bench_graph.run(quick=True)
    for key in KEYS:
        assert key in figures, key
        assert math.isfinite(figures[key]), (key, figures[key])
    assert figures["graph_states_sent"] > 0
    assert figures["graph_commands_matched"] > 0  # the echo identified commands
    assert figures["graph_unidentified_echoes"] == 0
    assert figures["graph_latency_ms_p50"] <= figures["graph_latency_ms_p99"]
    assert 0.0 <= figures["graph_missed_cycles_pct"] <= figures["graph_late_cycles_pct"] <= 100.0
    assert figures["graph_controller_exit_code"] == 0
    # the floor (bare echo peer) ran in the same call, matched its answers, and the ratios are its
    assert figures["graph_peer"] == "controller"
    assert figures["graph_floor_commands_matched"] > 0
    assert figures["graph_floor_unidentified_echoes"] == 0
    for q in ("p50", "p99"):
        floor = figures[f"graph_floor_latency_ms_{q}"]
        assert math.isfinite(floor) and floor > 0.0
        assert math.isclose(figures[f"graph_latency_ratio_{q}"], figures[f"graph_latency_ms_{q}"] / floor)


def test_with_floor_puts_the_floor_beside_each_figure() -> None:
    figures = {"graph_latency_ms_p50": 1.5, "graph_latency_ms_p99": 4.0, "graph_controller_cpu_pct": 50.0}
    floor = {"graph_latency_ms_p50": 0.5, "graph_latency_ms_p99": 0.0, "graph_controller_cpu_pct": 20.0,
             "graph_host_cpu_pct": 60.0}
    out = bench_graph.with_floor(figures, floor)
    assert out["graph_latency_ratio_p50"] == 3.0
    assert math.isnan(out["graph_latency_ratio_p99"])  # no floor, no ratio
    assert out["graph_floor_peer_cpu_pct"] == 20.0 and out["graph_floor_host_cpu_pct"] == 60.0
    assert math.isnan(out["graph_floor_missed_cycles_pct"])
    assert out["graph_latency_ms_p50"] == 1.5

def test_bad_configuration_is_refused() -> None:
    with pytest.raises(bench_graph.BenchGraphError, match="state_rate_hz"):
        bench_graph.BenchGraphConfig(state_rate_hz=0.0)
    with pytest.raises(bench_graph.BenchGraphError, match="executor"):
        bench_graph.BenchGraphConfig(executor="fast")
    with pytest.raises(bench_graph.BenchGraphError, match="peer"):
        bench_graph.BenchGraphConfig(peer="nobody")


def test_echo_table_separates_configurations() -> None:
    """The arm configurations give EE positions far apart compared with the matching tolerance."""
    from mm_coordination.model import WholeBodyModel

    import numpy as np

    model = WholeBodyModel()
    q, ee = bench_graph._arm_configurations(model, 50, 1e-4)
    assert q.shape == (50, 7) and ee.shape == (50, 3)
    spacing = np.linalg.norm(np.diff(ee, axis=0), axis=1)
    assert spacing.min() > 1e-6  # m; the benchmark matches within spacing / 100


def test_pooled_rounds_pool_latencies_and_counts() -> None:
    import numpy as np

    def round_(latencies_ms: list[float], sent: int, missed: int, cpu: float) -> tuple[dict, np.ndarray]:
        figures = {"graph_states_sent": sent, "graph_missed_cycles": missed, "graph_late_cycles": missed,
                   "graph_commands_matched": sent - missed, "graph_unidentified_echoes": 0,
                   "graph_controller_cpu_pct": cpu, "graph_bench_cpu_pct": cpu, "graph_host_cpu_pct": cpu}
        return figures, np.array(latencies_ms) * 1e6

    out = bench_graph.pooled([round_([1.0, 2.0], 3, 1, 40.0), round_([3.0, 4.0, 5.0], 3, 0, 60.0)])
    assert out["graph_rounds"] == 2
    assert out["graph_latency_ms_p50"] == 3.0 and out["graph_latency_ms_max"] == 5.0
    assert out["graph_states_sent"] == 6 and math.isclose(out["graph_missed_cycles_pct"], 100.0 / 6)
    assert out["graph_controller_cpu_pct"] == 50.0
