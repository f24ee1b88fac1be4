"""Units (rig/record/units.py): from the names, and in every signal column's Parquet metadata."""

from __future__ import annotations

from rig.record.units import unit_of


def test_units_come_from_the_names():
    assert [unit_of(c) for c in ("t_s", "y_pa_pa", "ref_a_mps2", "ctrl_q_bar_s", "true_ta_k", "ctrl_theta1")] == [
        "s", "Pa", "m/s^2", "bar/s", "K", "1/kg",
    ]  # fmt: skip


def test_every_signal_column_carries_its_unit_in_the_parquet_field_metadata(sim_run, socketcan_run):
    import pyarrow.parquet as pq

    for run_dir in (sim_run.out_dir, socketcan_run.out_dir):
        schema = pq.read_schema(run_dir / "signals.parquet")
        units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}
        assert all(units.values()), [k for k, v in units.items() if not v]  # every column of these runs has one
        assert units["y_pa_pa"] == "Pa" and units["t_s"] == "s" and units["u_v"] == "V"
        assert units == {k: unit_of(k) for k in units}
