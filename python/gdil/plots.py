"""Figures of one trial (matplotlib, Agg): joint profiles (paper Fig. 16),
end-effector position and velocity (Fig. 17), D along the path with and
without the pose optimiser, and the detected boxes (Fig. 6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_trial_plots(log, out_dir: Path, robot=None) -> list[Path]:
    """Write the PNG figures of a recorded trial (``run_trial(..., record=True)``)."""
    plt = _plt()
    out_dir = Path(out_dir)
    paths: list[Path] = []
    picks = log.picks
    if picks:
        # Fig. 16: executed joint angles over the whole task.
        fig, ax = plt.subplots(figsize=(9, 4.5))
        t = np.concatenate([p.dense_t for p in picks])
        q = np.concatenate([p.dense_q for p in picks])
        for j in range(q.shape[1]):
            ax.plot(t, q[:, j], lw=1.2, label=f"joint {j + 1}")
        ax.set(xlabel="simulated time (s)", ylabel="joint angle (rad)", title="Joint profiles")
        ax.legend(ncol=4, fontsize=8)
        fig.tight_layout()
        paths.append(out_dir / "joints.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

        # Fig. 17: end-effector position and velocity, executed vs planned.
        tcp = np.concatenate([p.dense_tcp for p in picks])
        vel = np.gradient(tcp, t, axis=0) if len(t) > 1 else np.zeros_like(tcp)
        fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
        for k, axis in enumerate("xyz"):
            axes[0, k].plot(t, tcp[:, k], lw=1.2, label="executed")
            off = 0.0
            for p in picks:
                t0 = p.dense_t[0] if len(p.dense_t) else off
                axes[0, k].plot(t0 + p.trajectory.times, p.trajectory.ee_path[:, k], "k.", ms=3)
            axes[0, k].set(title=f"{axis} (m)")
            axes[1, k].plot(t, vel[:, k], lw=1.0)
            axes[1, k].set(title=f"v{axis} (m/s)", xlabel="simulated time (s)")
        axes[0, 0].legend(["executed", "planned waypoints"], fontsize=8)
        fig.tight_layout()
        paths.append(out_dir / "end_effector.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

        # D along the path: pose optimiser vs damped least squares on the same targets.
        p0 = picks[0]
        tr = p0.trajectory
        fig, ax = plt.subplots(figsize=(8, 4))
        ax.plot(tr.times, tr.manipulability, "o-", ms=3, label="A-PSO pose optimiser (planned)")
        if len(p0.executed_d):
            ax.plot(tr.times, p0.executed_d, "-", lw=1, label="executed")
        if robot is not None:
            q_prev, q_dls = tr.q[0], []
            for T in tr.target_poses:  # warm-started waypoint after waypoint, like a path
                q_prev = np.asarray(robot.ik(T, q_prev).q, dtype=float)
                q_dls.append(q_prev)
            d_dls = np.asarray(robot.manipulability(np.array(q_dls), tr.directions), dtype=float)
            ax.plot(tr.times, d_dls, "s--", ms=3, label="damped least squares IK")
        ax.set(xlabel="time (s)", ylabel="D (Eq. 26)", title=f"Manipulability ({p0.object})")
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(out_dir / "manipulability.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    if log.detections:
        from .grasp import plot_detection

        paths.append(out_dir / "detection.png")
        plot_detection(log.detections[0], paths[-1])
    return paths
