"""The paper-style figures of ``mecanum-sim compare --figures DIR`` (its Figs. 9-20) as PNG files: per scenario the
trajectories over the reference, dl(t) and dphi(t). Needs matplotlib (``pip install 'mecanum-sim[plot]'``)."""

from __future__ import annotations

from pathlib import Path as FilePath

from mecanum_sim.io.files import atomic_output

_STYLES = {"fixed_run": ("tab:blue", "traditional MPC"), "anfis_run": ("tab:red", "MPC based on ANFIS")}
_SERIES = (("dl", "dl_signed", "signed dl [cm] (100 x m)"), ("dphi", "dphi", "dphi [0.01 rad]"))


def write_comparison_figures(comparison, folder: FilePath) -> list[FilePath]:
    """Write three figures per scenario of a :class:`~mecanum_sim.runs.compare.Comparison` into ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for case in comparison.scenarios:
        backend, path, disturbed = case.scenario
        runs = {role: getattr(case, role) for role in _STYLES}
        tag = f"{path}_{'push' if disturbed else 'nopush'}_{backend}"
        title = f"{path}, {'with' if disturbed else 'without'} disturbance, {backend} backend"
        fig, ax = plt.subplots(figsize=(5.5, 5))
        ref = case.fixed_run.reference
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
        for role, (color, name) in _STYLES.items():
            ax.plot(runs[role].pose[:, 0], runs[role].pose[:, 1], color=color, lw=1.2, label=name)
        ax.set_xlabel("X [m]")
        ax.set_ylabel("Y [m]")
        ax.set_aspect("equal")
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"trajectory: {title}", fontsize=9)
        files.append(_save(fig, folder / f"trajectory_{tag}.png", plt))
        for series, field, unit in _SERIES:
            fig, ax = plt.subplots(figsize=(6.5, 3.2))
            for role, (color, name) in _STYLES.items():
                ax.plot(runs[role].t, getattr(runs[role], field), color=color, lw=1.2, label=name)
            if disturbed and case.fixed_run.push is not None:
                ax.axvline(case.fixed_run.push.time_s, color="0.5", ls=":", lw=1, label="push")
            ax.set_xlabel("t [s]")
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=8)
            ax.set_title(f"{series}: {title}", fontsize=9)
            files.append(_save(fig, folder / f"{series}_{tag}.png", plt))
    return files


def _save(fig, file: FilePath, plt) -> FilePath:
    try:
        fig.tight_layout()
        with atomic_output(file, "figure") as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return file
