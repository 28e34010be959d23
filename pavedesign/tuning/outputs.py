"""Files of a study: ``trials.csv``, ``pareto.png``, ``importance.png`` and, for the MRAC,
``stability_map.png`` (used by ``pavedesign tune`` and the notebooks)."""

from __future__ import annotations

from pathlib import Path

from ..errors import SettingsError
from ._optuna import optuna
from .results import map_parameters, param_importances, stability_region, write_trials_csv
from .study import study_config

__all__ = ["write_outputs"]


def write_outputs(
    study: optuna.Study, out_dir: str | Path, *, map_points: int = 7, dpi: int = 120
) -> tuple[dict[str, Path], dict[str, str]]:
    """Write the CSV of trials and the figures of a study into ``out_dir``.

    Parameters
    ----------
    study
        A pavedesign tuning study.
    out_dir
        Directory (created if needed).
    map_points
        Grid size per axis of the MRAC's stable-region map (0: no map).
    dpi
        Resolution of the PNG files.

    Returns
    -------
    (files, skipped)
        ``{"trials": ..., "pareto": ..., "importance": ..., "stability_map": ...}`` of the
        files written, and the reason for each figure that could not be drawn yet (for
        instance importances with fewer than two complete trials).
    """
    import matplotlib.pyplot as plt

    from .plots import plot_param_importances, plot_pareto_front, plot_stability_region

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {"trials": write_trials_csv(study, out / "trials.csv")}
    skipped: dict[str, str] = {}

    def save(key: str, fig) -> None:
        path = out / f"{key}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        files[key] = path

    save("pareto", plot_pareto_front(study))
    try:
        imp = param_importances(study)
    except SettingsError as e:
        skipped["importance"] = str(e)
    else:
        title = f"Parameter importance, study '{study.study_name}'"
        save("importance", plot_param_importances(imp, title=title))
    if study_config(study).controller == "mrac":
        if map_points >= 2:
            at = map_parameters(study)
            note = f"reference model t_s = {at['t_s']:.3g} s, rho = {at['rho']:.3g}" + (
                f" (best feasible trial {int(at['trial'])})" if "trial" in at else ""
            )
            smap = stability_region(study, map_points)
            save("stability_map", plot_stability_region(smap, study, note=note, at=at))
        else:
            skipped["stability_map"] = "map_points < 2"
    return files, skipped
