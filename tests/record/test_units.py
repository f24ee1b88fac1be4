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


def test_every_built_in_column_says_what_it_is(sim_run, socketcan_run):
    """Every column a built-in controller on the sim or CAN backend writes has a description, in the Parquet field
    metadata beside its unit; a new diagnostic without words fails here."""
    import pyarrow.parquet as pq

    from rig.controllers import REGISTRY, controller_class
    from rig.plant.kernels import STATE_NAMES
    from rig.record.units import words_of

    names = {f"true_{n}" for n in STATE_NAMES}
    for e in REGISTRY.entries():
        if e.origin == "built-in":
            names |= {f"ctrl_{n}" for n in controller_class(e.name).diagnostic_names}
    assert [n for n in sorted(names) if not words_of(n)] == []
    for run_dir in (sim_run.out_dir, socketcan_run.out_dir):
        schema = pq.read_schema(run_dir / "signals.parquet")
        words = {f.name: (f.metadata or {}).get(b"description", b"").decode() for f in schema}
        assert all(words.values()), [k for k, v in words.items() if not v]
        assert words == {k: words_of(k) for k in words}
    assert words_of("ctrl_my_plugin_signal") == ""  # a plug-in's diagnostic: no words rather than wrong ones
