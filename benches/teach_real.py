"""gdil teach on real kinesthetic teaching (issue 22): a pick and a place a person taught.

Public recordings of a Franka Panda taught by hand with a gripper are rare, and no ROS
bag of a whole pick-and-place with the arm's joint states and the gripper was found.
The closest are the skills of platonics-delft/franka_learning_from_demonstrations
(``manipulation_tasks_panda/trajectory_manager/trajectories/peg_pick.npz`` and
``peg_place.npz`` at commit 4c2c6bc, fetched with git, not part of gdil): the hand's
pose (``traj``, ``ori``: w, x, y, z) and the gripper command (``grip``: 0 closed,
0.02 open) recorded at 20 Hz while a person guided the arm in gravity compensation:
a pick (a short approach blended into a slow, creeping descent, the close, the lift)
and a place (a descent with a 2 s hesitation half way, the open, the retreat).

This script joins them into one take: the real pick, a 2.5 s min-jerk transport to the
place moved 30 cm aside (the skills were taught at one spot; a pick-and-place needs a
transport between), the real place; it solves the arm's joint angles by IK on the
MuJoCo Panda, writes the take as a CSV (t, 7 joint angles, gripper width) and runs
``gdil teach`` on it, printing the table and where the plot went.

Usage: ``python benches/teach_real.py --data DIR [--out DIR]`` (DIR holds the two .npz;
the default is ``$GDIL_REAL_TEACHING``). Without the data it says so and exits 0.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

RATE = 20.0  # the recorder's rospy.Rate


def load_skill(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions (n, 3), quaternions w, x, y, z (n, 4), gripper width (n,)) of one skill."""
    d = np.load(path)
    grip = d["grip"].ravel()
    # the command is 0 (grasp) or 0.02 (open); the fingers' width is not recorded
    width = np.where(grip > 0.01, 0.08, 0.0)
    return d["traj"].T.astype(float), d["ori"].T.astype(float), width


def join(pick, place, offset=(0.0, -0.30, 0.0), transport=2.5, pause=0.5):
    """pick + a min-jerk transport to the place moved by ``offset`` + the place."""
    from gdil.geometry import min_jerk

    (P1, Q1, W1), (P2, Q2, W2) = pick, place
    P2 = P2 + np.asarray(offset)
    n_pause, n_tr = int(pause * RATE), int(transport * RATE)
    s = min_jerk(np.linspace(0.0, 1.0, n_tr))
    Pt = P1[-1] + s[:, None] * (P2[0] - P1[-1])
    Qt = np.repeat(Q1[-1:], n_tr, axis=0)  # the hand keeps its orientation
    P = np.vstack([P1, np.repeat(P1[-1:], n_pause, 0), Pt, np.repeat(P2[:1], n_pause, 0), P2])
    Q = np.vstack([Q1, np.repeat(Q1[-1:], n_pause, 0), Qt, np.repeat(Q2[:1], n_pause, 0), Q2])
    held = W1[-1]  # the place starts holding the object, as the pick ends
    W = np.concatenate([W1, np.full(2 * n_pause + n_tr, held), W2])
    return np.arange(len(P)) / RATE, P, Q, W


def joint_angles(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Arm joint angles (n, 7) reaching the TCP poses, by IK on the MuJoCo Panda."""
    from gdil.geometry import _matrix_from_quat
    from gdil.sim import SiteIK, build_scene

    scene = build_scene([])
    ik = SiteIK(scene.model, scene.tcp_site, scene.arm_joints, q_rest=scene.home)
    q = np.asarray(scene.home, dtype=float)
    out = np.empty((len(P), 7))
    worst = 0.0
    for i, (p, quat) in enumerate(zip(P, Q, strict=True)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = _matrix_from_quat(quat / np.linalg.norm(quat)), p
        res = ik.solve(T, q, iterations=200 if i == 0 else 50)
        q, out[i] = res.q, res.q
        worst = max(worst, float(res.pos_err))
    print(f"IK: worst TCP position error {1e3 * worst:.2f} mm over {len(P)} poses")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=os.environ.get("GDIL_REAL_TEACHING"))
    ap.add_argument("--out", default="teach-real-out")
    args = ap.parse_args()
    data = Path(args.data) if args.data else None
    files = [data / "peg_pick.npz", data / "peg_place.npz"] if data else []
    if not files or not all(f.exists() for f in files):
        print("no real teaching data: give --data DIR with peg_pick.npz and peg_place.npz")
        return 0
    from gdil.cli import main as gdil

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t, P, Q, W = join(load_skill(files[0]), load_skill(files[1]))
    q = joint_angles(P, Q)
    csv = out / "peg_pick_place.csv"
    header = "t," + ",".join(f"panda_joint{i}" for i in range(1, 8)) + ",gripper_width"
    np.savetxt(
        csv, np.column_stack([t, q, W]), delimiter=",", header=header, comments="", fmt="%.10g"
    )
    return gdil(["teach", str(csv), "--out", str(out / "taught")])


if __name__ == "__main__":
    sys.exit(main())
