"""Equal tuning (cosim/wirestripper/tuning.py): one seeded procedure and budget for every controller,
its winners the controllers' defaults, and the mechanism itself on a small budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.blocks import BLOCKS
from cosim.wirestripper import tuning
from cosim.wirestripper.study import CABLE_POPULATION, controller_names


def test_every_controller_is_tuned_by_the_same_search():
    assert set(tuning.TUNING_SPACE) == set(controller_names())
    for controller, space in tuning.TUNING_SPACE.items():
        points = tuning.candidates(controller)
        assert len(points) == tuning.CANDIDATES + 1 and points[0] == tuning.hand_defaults(controller)
        for name, (low, high) in space.items():
            values = np.log10([p[name] for p in points[1:]])
            assert low <= 10 ** values.min() and 10 ** values.max() <= high
            # a Latin hypercube: one point in each of the CANDIDATES equal strata of the log range
            strata = np.floor((values - np.log10(low)) / (np.log10(high) - np.log10(low)) * tuning.CANDIDATES)
            assert sorted(strata) == list(range(tuning.CANDIDATES))
        assert tuning.candidates(controller) == points  # seeded


def test_the_training_and_held_out_cables_are_the_population_and_disjoint():
    train = tuning.draw_cables(tuning.TRAINING_CABLES, tuning.TRAINING_SEED)
    test = tuning.draw_cables(tuning.HELD_OUT_CABLES, tuning.HELD_OUT_SEED)
    for cable in train + test:
        for name, table in CABLE_POPULATION.items():
            assert table["min"] <= cable[f"cable.{name}"] <= table["max"]
    assert not {c["cable.seed"] for c in train} & {c["cable.seed"] for c in test}
    assert all(a != b for a in train for b in test)


def test_the_tuned_gains_are_the_controllers_defaults():
    gains = tuning.tuned_gains()
    assert set(gains) == set(controller_names())  # every controller went through the procedure
    for controller, values in gains.items():
        assert set(values) == set(tuning.TUNING_SPACE[controller])
        cls = BLOCKS[controller]
        tuned = {spec.name: spec.start for spec in cls.declared_variables()}
        # the source's own parameter tables, read apart from declared_variables
        source = {spec.name: spec.start for spec in [*cls.COMMON, *cls.VARIABLES]}
        for name, value in values.items():
            assert tuned[name] == value and math.isfinite(value)
            assert tuning.hand_defaults(controller)[name] == source[name]
        untuned = {name: start for name, start in tuned.items() if name not in values}
        assert untuned == {name: source[name] for name in untuned}  # nothing else changed

    class Mine(BLOCKS["rls_impedance"]):  # a user's subclass: not what was tuned
        pass

    own = {spec.name: spec.start for spec in Mine.declared_variables()}
    assert own["m_impedance"] == {s.name: s.start for s in [*Mine.COMMON, *Mine.VARIABLES]}["m_impedance"]


def test_the_procedure_picks_the_candidate_of_least_mean_objective(tmp_path):
    """Two gain sets beside the defaults on one training cable, a short run: the winner is the argmin
    of the mean objective, which is the runs' own force_iae_Ns; the held-out runs report both."""
    result = tuning.tune_controller("pid_force", tmp_path, n_candidates=2, training=2, held_out=1,
                                    executor="serial", stop=2.5)
    table = result.candidates
    assert len(table) == 3 and list(table.columns) == ["kp", "ki", "kd", tuning.OBJECTIVE]
    best_row = table.loc[table[tuning.OBJECTIVE].idxmin()]
    assert result.best == {name: best_row[name] for name in ("kp", "ki", "kd")}
    from cosim.sweep import open_sweep

    summary = open_sweep(tmp_path / "pid_force" / "training").summary.sort_values("point")
    per_set = summary[tuning.OBJECTIVE].to_numpy().reshape(3, 2).mean(axis=1)
    assert table[tuning.OBJECTIVE].to_numpy() == pytest.approx(per_set, rel=1e-12)
    assert np.isfinite(result.held_out["defaults"]) and np.isfinite(result.held_out["tuned"])
