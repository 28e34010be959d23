"""Settings of a tuning study: :class:`StudyConfig` (a frozen dataclass, one docstring per field).

A study is identified by its name in an Optuna storage; the configuration that
defines what its objective values *mean* (controller, objectives, scenario, plant
set, classification tolerances) is stored with it (:meth:`StudyConfig.to_dict`), so
that a later run on the same study cannot silently mix incomparable trials, and
``pavedesign tune ... --resume`` continues with exactly the stored settings.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..checks import (
    check_choice,
    check_fraction,
    check_ms_max,
    check_positive,
    check_positive_int,
)
from ..errors import SettingsError
from ..scenarios import (
    Scenario,
    block_scenario,
    disturbance_scenario,
    step_scenario,
    wheel_pass_scenario,
)
from .spaces import (
    ConstrainedDMPCObserverSpace,
    ConstrainedDMPCSpace,
    DMPCObserverSpace,
    DMPCSpace,
    MRACSpace,
    PIDSpace,
    SearchSpace,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_GRACE_S",
    "DEFAULT_HEARTBEAT_S",
    "DEFAULT_OBJECTIVES",
    "DEFAULT_STORAGE",
    "FREE_FIELDS",
    "OBJECTIVES",
    "ROBUST",
    "SAMPLERS",
    "SCENARIOS",
    "StudyConfig",
    "OBSERVER_SPACES",
    "default_space",
    "space_class",
]

#: Default storage of the studies: an SQLite file in the working directory.
DEFAULT_STORAGE = "sqlite:///tuning.db"

#: Seconds between two heartbeats of a running trial (Optuna's RDBStorage).
DEFAULT_HEARTBEAT_S = 10
#: Seconds without heartbeat after which any worker fails a trial and retries it.
DEFAULT_GRACE_S = 30

#: Controllers a study can tune, with their search-space classes.
CONTROLLERS: Mapping[str, type[SearchSpace]] = {
    "dmpc": DMPCSpace,
    "dmpc_constrained": ConstrainedDMPCSpace,
    "mrac": MRACSpace,
    "pid": PIDSpace,
}

#: Controllers that take ``observer = True`` (load-only output feedback), with the search
#: spaces that add the Kalman filter's process-noise variance.
OBSERVER_SPACES: Mapping[str, type[SearchSpace]] = {
    "dmpc": DMPCObserverSpace,
    "dmpc_constrained": ConstrainedDMPCObserverSpace,
}

#: Objectives (all minimised), with their unit for tables and plot labels.
OBJECTIVES: Mapping[str, str] = {
    "iae": "IAE of y - r (t s)",
    "ise": "ISE of y - r (t^2 s)",
    "tv": "total variation of u (V)",
    "energy": "relief-valve energy, Eq. 5 (kJ)",
}

#: Default objectives: tracking (IAE) against smoothness of the valve command.
DEFAULT_OBJECTIVES: tuple[str, ...] = ("iae", "tv")

#: How the objectives of a trial are aggregated over its plant set (``--robust``): the
#: mean, or the worst plant (the largest value, every objective being minimised).  The
#: constraints always take the worst plant, whichever is chosen: a trial is feasible only
#: if every plant meets them.
ROBUST: Mapping[str, Callable[..., Any]] = {"mean": np.mean, "worst": np.max}

#: Samplers: ``tpe`` (multi-objective TPE, constraint-aware), ``nsga2`` (NSGA-II,
#: constraint-aware), ``random``, ``grid`` (Optuna's GridSampler over
#: :meth:`~pavedesign.tuning.spaces.SearchSpace.grid`).
SAMPLERS: tuple[str, ...] = ("tpe", "nsga2", "random", "grid")

#: The scenario factories of :mod:`pavedesign.scenarios` by name.
SCENARIOS: Mapping[str, Callable[..., Scenario]] = {
    "step": step_scenario,
    "block": block_scenario,
    "disturbance": disturbance_scenario,
    "wheel_pass": wheel_pass_scenario,
}

#: The fields of :class:`StudyConfig` a new run on a stored study may change.  Every other
#: field defines what the objective values mean or how the study searches: a run that
#: changes one would mix incomparable trials (its Pareto front and importances would describe
#: neither), so a stored study refuses it; a new search is a new study (``--study NAME``).
FREE_FIELDS: tuple[str, ...] = ("seed", "extra")


def space_class(controller: str, observer: bool = False) -> type[SearchSpace]:
    """The search-space class of ``controller`` (:data:`CONTROLLERS`), or with
    ``observer`` its output-feedback variant (:data:`OBSERVER_SPACES`).

    Raises
    ------
    SettingsError
        For an unknown controller, or ``observer`` with a controller that has none.
    """
    check_choice("controller", controller, CONTROLLERS)
    if not isinstance(observer, bool):
        raise SettingsError(f"observer = {observer!r} must be True or False")
    if not observer:
        return CONTROLLERS[controller]
    if controller not in OBSERVER_SPACES:
        raise SettingsError(
            f"observer = True with controller = {controller!r}: only {list(OBSERVER_SPACES)} "
            "have an observer; drop --observer or tune a DMPC"
        )
    return OBSERVER_SPACES[controller]


def default_space(controller: str, observer: bool = False) -> SearchSpace:
    """The default search space of ``controller`` (see :data:`CONTROLLERS`; with
    ``observer``, :data:`OBSERVER_SPACES`)."""
    return space_class(controller, observer)()


@dataclass(frozen=True)
class StudyConfig:
    """What a tuning study searches, how a trial is evaluated, and how it is sampled.

    Change it with :func:`dataclasses.replace`; every field is checked on construction.
    """

    controller: str
    """A name of :data:`CONTROLLERS`: ``"dmpc"``, ``"dmpc_constrained"``, ``"mrac"``, ``"pid"``."""
    space: SearchSpace | None = None
    """Search space (default: :func:`default_space` of the controller and ``observer``)."""
    objectives: tuple[str, ...] = DEFAULT_OBJECTIVES
    """Objectives to minimise, from :data:`OBJECTIVES` (one or more: multi-objective)."""
    scenario: str = "step"
    """Evaluation scenario, a name of :data:`SCENARIOS` (default: the paper's 0.5 t -> 4 t)."""
    duration_s: float | None = None
    """Length of the evaluation run (s); ``None`` keeps the scenario's default."""
    n_plants: int = 1
    """Plants of each trial: the nominal one and ``n_plants - 1`` of
    :func:`pavedesign.scenarios.perturbed_plants` (objectives as ``robust`` says,
    constraints on every plant)."""
    rel_spread: float = 0.1
    """Relative half-width of the parameter perturbation of the extra plants."""
    plant_seed: int = 0
    """Seed of the perturbed plants (the same plants for every trial)."""
    robust: str = "mean"
    """The objectives over the plant set, a name of :data:`ROBUST`: ``"mean"`` or
    ``"worst"`` (the largest value of each objective: a min-max design)."""
    tol: float = 0.02
    """Tracking tolerance of the stability classification, as a fraction of the
    reference step (the criterion of :func:`pavedesign.analysis.stability_map`)."""
    window_s: float = 10.0
    """Final window of the run over which tracking is judged (s)."""
    model: str = "apt_load_system"
    """Model name or TOML path (:func:`pavedesign.plant.load_model`)."""
    output: str = "load_t"
    """Controlled output."""
    max_qp_failure_rate: float = 0.0
    """Constrained DMPC: admissible share of samples whose QP failed (0: none)."""
    ms_max: float | None = 1.4
    """PID: robustness constraint on the maximum sensitivity (``None``: none)."""
    observer: bool = False
    """DMPCs: load-only output feedback: a Kalman filter
    (:func:`pavedesign.estimation.design_kalman`) of the space's ``process_noise``
    (:data:`OBSERVER_SPACES`), every run with the default transducer noise seeded with
    ``plant_seed``."""
    sampler: str = "tpe"
    """One of :data:`SAMPLERS`."""
    grid_points: int = 3
    """Values per range of a grid sweep (``sampler = "grid"``); choices give all theirs."""
    population_size: int = 20
    """NSGA-II population size."""
    seed: int | None = 0
    """Seed of the sampler (each worker and each run derives its own from it);
    ``None``: not reproducible."""
    extra: Mapping[str, Any] = field(default_factory=dict)
    """Free-form notes stored with the study (not used by the evaluation)."""

    def __post_init__(self) -> None:
        cls = space_class(self.controller, self.observer)
        space = cls() if self.space is None else self.space
        if type(space) is not cls:
            with_obs = " with observer = True" if self.observer else ""
            raise SettingsError(
                f"space = {type(space).__name__} does not fit controller {self.controller!r}"
                f"{with_obs}; use {cls.__name__}"
            )
        object.__setattr__(self, "space", space)
        objectives = (self.objectives,) if isinstance(self.objectives, str) else self.objectives
        objectives = tuple(objectives)
        if not objectives or any(o not in OBJECTIVES for o in objectives):
            raise SettingsError(
                f"objectives = {self.objectives!r}; choose one or more of {list(OBJECTIVES)}"
            )
        if len(set(objectives)) != len(objectives):
            raise SettingsError(f"objectives = {self.objectives!r} lists an objective twice")
        object.__setattr__(self, "objectives", objectives)
        check_choice("scenario", self.scenario, SCENARIOS)
        if self.duration_s is not None:
            check_positive("duration_s", self.duration_s)
        check_positive_int("n_plants", self.n_plants)
        check_fraction("rel_spread", self.rel_spread, allow_zero=True, what="e.g. 0.1 for 10 %")
        check_positive_int("plant_seed", self.plant_seed, minimum=0, what="seed of the plants")
        check_choice(
            "robust", self.robust, ROBUST, what="how the objectives are aggregated over the plants"
        )
        check_fraction("tol", self.tol, what="e.g. 0.02")
        check_positive("window_s", self.window_s)
        check_fraction("max_qp_failure_rate", self.max_qp_failure_rate, allow_zero=True)
        if self.ms_max is not None:
            check_ms_max(self.ms_max, error=SettingsError)
        check_choice("sampler", self.sampler, SAMPLERS)
        if self.sampler == "grid":
            space.grid(self.grid_points)  # raises for a bad grid
        check_positive_int("population_size", self.population_size, minimum=2)
        if self.seed is not None:
            check_positive_int("seed", self.seed, minimum=0, what="the sampler's, or None")
        dur = self.make_scenario().duration_s
        if self.window_s >= dur:
            raise SettingsError(
                f"window_s = {self.window_s} s must be shorter than the run ({dur} s)"
            )
        object.__setattr__(self, "extra", dict(self.extra))

    # ------------------------------------------------------------------ derived
    def make_scenario(self) -> Scenario:
        """The evaluation scenario (:data:`SCENARIOS` with ``duration_s`` if given)."""
        factory = SCENARIOS[self.scenario]
        return factory() if self.duration_s is None else factory(duration_s=self.duration_s)

    @property
    def search_space(self) -> SearchSpace:
        """:attr:`space`, which ``__post_init__`` has filled with the default if it was None.

        Raises
        ------
        SettingsError
            Only if ``space`` was set to ``None`` behind the frozen dataclass's back.
        """
        if self.space is None:
            raise SettingsError("StudyConfig.space is None; build the configuration normally")
        return self.space

    @property
    def aggregation(self) -> str:
        """The objective and constraint values over the plant set, in words (as the summary
        and the Pareto plot say it): ``"objectives: worst of 10 plants (nominal + 9 with
        Table I +-10 %, plant seed 0); constraints: every plant"``; with one plant
        ``"objectives and constraints: nominal plant"``."""
        if self.n_plants <= 1:
            return "objectives and constraints: nominal plant"
        return (
            f"objectives: {self.robust} of {self.n_plants} plants (nominal + {self.n_plants - 1}"
            f" with Table I +-{100 * self.rel_spread:.3g} %, plant seed {self.plant_seed}); "
            "constraints: every plant"
        )

    @property
    def directions(self) -> list[Literal["minimize"]]:
        """Optuna directions: every objective is minimised."""
        return ["minimize"] * len(self.objectives)

    # ------------------------------------------------------------------ storage
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (stored in the study's user attributes)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out.update(space=self.search_space.describe(), objectives=list(self.objectives))
        return {**out, "extra": dict(self.extra)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyConfig:
        """Rebuild a configuration from :meth:`to_dict` (the search space from its text)."""
        data = dict(data)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise SettingsError(f"stored configuration has unknown fields {sorted(unknown)}")
        space_text = data.pop("space", None)
        space = default_space(data.get("controller", ""), bool(data.get("observer", False)))
        if space_text is not None:
            space = space.with_overrides(dict(space_text))
        if "objectives" in data:
            data["objectives"] = tuple(data["objectives"])
        return cls(space=space, **data)

    def mismatch(self, stored: Mapping[str, Any]) -> list[str]:
        """Fields (but :data:`FREE_FIELDS`) that differ from a stored configuration, each as
        ``"name: stored X, now Y"``.

        A field missing from the stored configuration (a study stored before the field
        existed, e.g. ``robust``) counts as its default, which is what that study ran.
        """
        mine = self.to_dict()
        fields = dataclasses.fields(self)
        defaults = {f.name: f.default for f in fields if f.default is not dataclasses.MISSING}
        out = []
        for name in (f.name for f in fields if f.name not in FREE_FIELDS):
            a, b = mine.get(name), stored.get(name, defaults.get(name))
            if isinstance(a, list | tuple) and isinstance(b, list | tuple):
                a, b = list(a), list(b)
            if a != b:
                out.append(f"{name}: stored {b!r}, now {a!r}")
        return out
