"""Figures of one trial (matplotlib, Agg): joint profiles (paper Fig. 16),
end-effector position and velocity (Fig. 17), D along the path with and
without the pose optimiser, and the detected boxes (Fig. 6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..grasp import plot_detection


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
        for i, p in enumerate(picks):
            for j in range(p.dense_q.shape[1]):
                ax.plot(
                    p.dense_t,
                    p.dense_q[:, j],
                    f"C{j}",
                    lw=1.2,
                    label=f"joint {j + 1}" if i == 0 else None,
                )
        ax.set(xlabel="simulated time (s)", ylabel="joint angle (rad)", title="Joint profiles")
        ax.legend(ncol=4, fontsize=8)
        fig.tight_layout()
        paths.append(out_dir / "joints.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

        # Fig. 17: end-effector position and velocity (v = J_v(q) q̇), executed vs
        # planned; each pick is drawn on its own so the look-out moves between
        # picks (not logged) are not bridged by straight lines.
        fig, axes = plt.subplots(2, 3, figsize=(11, 5.5), sharex=True)
        for i, p in enumerate(picks):
            if not len(p.dense_t):
                continue
            if robot is not None:
                vel = np.einsum("nij,nj->ni", robot.jacobian(p.dense_q)[:, :3, :], p.dense_qd)
            else:
                vel = np.gradient(p.dense_tcp, p.dense_t, axis=0)
            for k, axis in enumerate("xyz"):
                axes[0, k].plot(p.dense_t, p.dense_tcp[:, k], "C0", lw=1.2)
                axes[0, k].plot(
                    p.dense_t[0] + p.trajectory.times, p.trajectory.ee_path[:, k], "k.", ms=3
                )
                axes[1, k].plot(p.dense_t, vel[:, k], "C0", lw=1.0)
                if i == 0:
                    axes[0, k].set(title=f"{axis} (m)")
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
            # a guarded place stops early: D only at the waypoints reached
            t_reached = tr.times[p0.execution.reached]
            ax.plot(t_reached, p0.executed_d, "-", lw=1, label="executed")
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
        paths.append(out_dir / "detection.png")
        plot_detection(log.detections[0], paths[-1])
    return paths
