"""Named reproductions of the papers' tables and figures (`prudent reproduce NAME`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

from prudent.errors import UnknownIdError, choices_message


@dataclass(frozen=True)
class ExperimentSpec:
    """A reproduction: its CLI arguments and the function that runs it from the parsed arguments."""

    id: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], dict]


def _experiments() -> dict[str, ExperimentSpec]:
    from prudent.experiments import (
        cap_carracing,
        cap_gridworld,
        cap_halfcheetah,
        cmbpo,
        model_free,
        mpc_toy,
        rce_goal,
    )

    specs = [
        cap_carracing.SPEC,
        cap_gridworld.SPEC,
        cap_halfcheetah.SPEC,
        cmbpo.SPEC,
        model_free.SPEC,
        mpc_toy.SPEC,
        rce_goal.SPEC,
    ]
    return {spec.id: spec for spec in specs}


def experiment_ids() -> list[str]:
    return sorted(_experiments())


def experiment_spec(name: str) -> ExperimentSpec:
    experiments = _experiments()
    if name not in experiments:
        raise UnknownIdError(choices_message("experiment", name, experiments))
    return experiments[name]
