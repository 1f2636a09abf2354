"""Figures of the Table II study: a 3-D view of one trial, and the error distribution per cell."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_trial_3d(details: dict, row: dict, grid, path: Path) -> None:
    """Transverse points (coloured by DBSCAN cluster), the fitted line, the true needle, the probe planes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    pts, line = details["points"], details.get("line")
    if len(pts):
        labels = line.labels if line is not None and line.labels is not None else np.full(len(pts), -1)
        for lab in sorted(set(labels.tolist())):
            sel = labels == lab
            ax.scatter(*pts[sel].T, s=10, label="DBSCAN noise" if lab < 0 else f"cluster {lab}")
    nd = details["scene"].needle
    ends = np.array([nd.entry, nd.entry + nd.length * np.asarray(nd.direction)])
    ax.plot(*ends.T, color="k", lw=2, label="true needle")
    if line is not None:
        t = (pts[line.inliers] - line.point) @ line.direction
        seg = line.at(np.array([t.min() - 5, t.max() + 5]))
        ax.plot(*seg.T, color="C3", lw=2, ls="--", label="fitted line")
    w, d = grid.width_mm / 2, grid.depth_mm
    corners = np.array([[-w, 0, 0, 1], [w, 0, 0, 1], [w, 0, d, 1], [-w, 0, d, 1]]).T
    for key, colour, name in (("T_mis", "C1", "probe plane, misaligned"), ("T_new", "C2", "probe plane, repositioned")):
        if key in details:
            quad = (details[key] @ corners)[:3].T
            ax.add_collection3d(Poly3DCollection([quad], alpha=0.15, facecolor=colour, edgecolor=colour))
            ax.plot(*np.vstack([quad, quad[:1]]).T, color=colour, lw=1, label=name)
    ax.set_box_aspect([float(np.ptp(getattr(ax, f"get_{a}lim")())) for a in "xyz"])  # millimetres alike on all axes
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z, depth (mm)")
    ax.invert_zaxis()
    outcome = "success" if row["success"] else f"failed: {row.get('failure')}"
    ax.set_title(f"dTheta {row['theta_deg']:g} deg, dP {row['dp_mm']:g} mm: {outcome}\n"
                 f"e_p {row['e_p_mm']:.2f} mm, e_theta {row['e_theta_deg']:.2f} deg", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_errors(rows: list[dict], path: Path) -> None:
    """Box plots of e_p and e_theta per (dTheta, dP) cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted({(r["theta_deg"], r["dp_mm"]) for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for ax, metric, label in ((axes[0], "e_p_mm", "e_p (mm)"), (axes[1], "e_theta_deg", "e_theta (deg)")):
        data = [[r[metric] for r in rows if (r["theta_deg"], r["dp_mm"]) == k and np.isfinite(r[metric])] for k in keys]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(keys) + 1), [f"{t:g}/{p:g}" for t, p in keys], rotation=45, fontsize=7)
        ax.set_xlabel("dTheta (deg) / dP (mm)")
        ax.set_ylabel(label)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
