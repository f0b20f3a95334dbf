"""The learning-curve PNG: evaluation position RMSE and return against training steps (M4 = the step-0 line)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from train.callbacks import read_eval_csv


def plot_learning_curve(eval_csv: str | Path, out_png: str | Path, title: str = "") -> Path | None:
    rows = read_eval_csv(eval_csv)
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([float(r["timesteps"]) for r in rows])
    order = np.argsort(steps, kind="stable")
    steps = steps[order]
    rmse = np.array([float(r["pos_rmse"]) for r in rows])[order]
    rmse_std = np.array([float(r.get("pos_rmse_std", "nan") or "nan") for r in rows])[order]
    reward = np.array([float(r["mean_reward"]) for r in rows])[order]
    effort = np.array([float(r["effort"]) for r in rows])[order]
    n = int(float(rows[0]["n_episodes"]))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    ax = axes[0]
    ax.plot(steps, rmse, "o-", ms=3, label="M4 + residual")
    if np.all(np.isfinite(rmse_std)):  # spread between episodes (evaluate.studies.compare pairs them)
        ax.fill_between(steps, rmse - rmse_std / np.sqrt(n), rmse + rmse_std / np.sqrt(n), alpha=0.2,
                        label="±1 s.e. over episodes (unpaired)")
    if steps[0] == 0:
        ax.axhline(rmse[0], color="k", ls="--", lw=1, label="M4 (step 0: zero residual)")
    ax.set_xlabel("training steps (RL steps)")
    ax.set_ylabel("mean position RMSE (m)")
    ax.set_title(f"eval: {n} held-out episodes, 40 s")
    ax.legend(fontsize=8)
    axes[1].plot(steps, reward, "o-", ms=3, color="C1")
    axes[1].set_xlabel("training steps")
    axes[1].set_ylabel("eval return")
    axes[2].plot(steps, effort, "o-", ms=3, color="C2")
    if steps[0] == 0:
        axes[2].axhline(effort[0], color="k", ls="--", lw=1)
    axes[2].set_xlabel("training steps")
    axes[2].set_ylabel(r"effort $\int\|\tau\|^2 dt$")
    for a in axes:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(out_png)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
