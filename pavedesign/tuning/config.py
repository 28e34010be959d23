"""Settings of a tuning study: :class:`StudyConfig` (a frozen dataclass, one docstring per field).

A study is identified by its name in an Optuna storage; the configuration that
defines what its objective values *mean* (controller, objectives, scenario, plant
set, classification tolerances) is stored with it (:meth:`StudyConfig.to_dict`), so
that a later run on the same study cannot silently mix incomparable trials, and
``pavedesign tune ... --resume`` continues with exactly the stored settings.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..checks import check_choice, check_positive, check_positive_int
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
    "OBJECTIVES",
    "ROBUST",
    "SAMPLERS",
    "SCENARIOS",
    "StudyConfig",
    "aggregation_text",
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

#: Fields of :class:`StudyConfig` that define what the objective values mean; a stored
#: study accepts a new run only when they are unchanged.
EVALUATION_FIELDS: tuple[str, ...] = (
    "controller",
    "observer",
    "objectives",
    "scenario",
    "duration_s",
    "n_plants",
    "rel_spread",
    "plant_seed",
    "robust",
    "tol",
    "window_s",
    "model",
    "output",
    "max_qp_failure_rate",
    "ms_max",
)

#: Fields that define how a study searches: a stored study refuses a run that changes them
#: too, since its trials would mix two searches (its Pareto front and importances would
#: describe neither).  A new search is a new study (``--study NAME``).
SEARCH_FIELDS: tuple[str, ...] = ("space", "sampler", "grid_points", "population_size")


def aggregation_text(
    n_plants: int, robust: str, rel_spread: float = 0.1, plant_seed: int = 0
) -> str:
    """What a study's objective and constraint values are over its plant set, in words
    (the summary, the CSV's readers and the Pareto plot say it so).

    ``aggregation_text(10, "worst")`` is ``"objectives: worst of 10 plants (nominal + 9
    with Table I +-10 %, plant seed 0); constraints: every plant"``; with one plant it is
    ``"objectives and constraints: nominal plant"``.
    """
    if n_plants <= 1:
        return "objectives and constraints: nominal plant"
    how = "worst" if robust == "worst" else "mean"
    return (
        f"objectives: {how} of {n_plants} plants (nominal + {n_plants - 1} with Table I "
        f"+-{100 * rel_spread:.3g} %, plant seed {plant_seed}); constraints: every plant"
    )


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
    """``"dmpc"`` (unconstrained Laguerre DMPC, vectorised evaluation),
    ``"dmpc_constrained"`` (OSQP every sample), ``"mrac"`` or ``"pid"``."""
    space: SearchSpace | None = None
    """Search space (default: :func:`default_space` of the controller and ``observer``)."""
    objectives: tuple[str, ...] = DEFAULT_OBJECTIVES
    """Objectives to minimise, from :data:`OBJECTIVES` (one or more: multi-objective)."""
    scenario: str = "step"
    """Evaluation scenario, a name of :data:`SCENARIOS` (default: the paper's
    0.5 t -> 4 t step; with dt = 0.1 s a 60 s run has 600 steps)."""
    duration_s: float | None = None
    """Length of the evaluation run (s); ``None`` keeps the scenario's default."""
    n_plants: int = 1
    """Plants each trial is evaluated on: the nominal one plus ``n_plants - 1`` with
    Table I perturbed (:func:`pavedesign.scenarios.perturbed_plants`).  Objectives are
    aggregated over them as ``robust`` says, constraints take the worst plant."""
    rel_spread: float = 0.1
    """Relative half-width of the parameter perturbation of the extra plants."""
    plant_seed: int = 0
    """Seed of the perturbed plants (the same plants for every trial)."""
    robust: str = "mean"
    """Objectives optimised over the plant set, a name of :data:`ROBUST`: ``"mean"`` (the
    average plant) or ``"worst"`` (the largest value of each objective over the plants,
    a min-max design).  The constraints apply to every plant either way."""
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
    """DMPC and constrained DMPC: load-only output feedback (issue 15).  Each trial
    designs a Kalman filter (:func:`pavedesign.estimation.design_kalman`) with the
    space's ``process_noise`` (:data:`OBSERVER_SPACES`) and runs every plant with the
    default transducer noise (:func:`pavedesign.estimation.default_sensor_noise`) seeded
    with ``plant_seed``, the same noise for every trial."""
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
        if not (_finite(self.rel_spread) and 0 <= self.rel_spread < 1):
            raise SettingsError(f"rel_spread = {self.rel_spread!r} must lie in [0, 1)")
        if isinstance(self.plant_seed, bool) or not isinstance(self.plant_seed, numbers.Integral):
            raise SettingsError(f"plant_seed = {self.plant_seed!r} must be an integer")
        check_choice(
            "robust", self.robust, ROBUST, what="how the objectives are aggregated over the plants"
        )
        if not (_finite(self.tol) and 0 < self.tol < 1):
            raise SettingsError(f"tol = {self.tol!r} must be a fraction in (0, 1), e.g. 0.02")
        check_positive("window_s", self.window_s)
        if not (_finite(self.max_qp_failure_rate) and 0 <= self.max_qp_failure_rate < 1):
            raise SettingsError(
                f"max_qp_failure_rate = {self.max_qp_failure_rate!r} must lie in [0, 1)"
            )
        if self.ms_max is not None and not (_finite(self.ms_max) and self.ms_max > 1):
            raise SettingsError(f"ms_max = {self.ms_max!r} must be > 1 (e.g. 1.4) or None")
        check_choice("sampler", self.sampler, SAMPLERS)
        if self.sampler == "grid":
            space.grid(self.grid_points)  # raises for a bad grid
        check_positive_int("population_size", self.population_size, minimum=2)
        if self.seed is not None and (
            isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral)
        ):
            raise SettingsError(f"seed = {self.seed!r} must be an integer or None")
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
        """Fields of :data:`EVALUATION_FIELDS` and :data:`SEARCH_FIELDS` that differ from a
        stored configuration, each as ``"name: stored X, now Y"``.

        A field missing from the stored configuration (a study stored before the field
        existed, e.g. ``robust``) counts as its default, which is what that study ran.
        """
        mine = self.to_dict()
        fields = dataclasses.fields(self)
        defaults = {f.name: f.default for f in fields if f.default is not dataclasses.MISSING}
        out = []
        for name in EVALUATION_FIELDS + SEARCH_FIELDS:
            a, b = mine.get(name), stored.get(name, defaults.get(name))
            if isinstance(a, list | tuple) and isinstance(b, list | tuple):
                a, b = list(a), list(b)
            if a != b:
                out.append(f"{name}: stored {b!r}, now {a!r}")
        return out


def _finite(v: object) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(float(v))
