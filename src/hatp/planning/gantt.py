"""Gantt charts of plans: one lane for the human, one for the robot (joint tasks on both)."""

from __future__ import annotations

from pathlib import Path

from hatp.planning.plan import Plan
from hatp.planning.problem import Agent, Mode

_COLORS = {Mode.HUMAN: "#4c78a8", Mode.ROBOT: "#f58518", Mode.BOTH: "#54a24b"}


def draw_gantt(
    plans: list[tuple[str, Plan]], path: Path | str, title: str = "", label_tasks: bool = True
) -> Path:
    """Draw one or more plans (e.g. planned and executed) as lanes; writes PNG or SVG.

    Args:
        plans: ``(label, plan)`` pairs; each gets a human and a robot lane.
        path: Output file; the suffix picks the format.
        title: Figure title.
        label_tasks: Write task names on the bars.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    lanes = [(f"{label} {agent.value}", plan, agent) for label, plan in plans for agent in Agent]
    fig, ax = plt.subplots(figsize=(14, 1.0 + 0.7 * len(lanes)))
    for row, (_, plan, agent) in enumerate(reversed(lanes)):
        for t in plan.lane(agent):
            ax.barh(
                row,
                t.duration,
                left=t.start,
                height=0.6,
                color=_COLORS[t.mode],
                edgecolor="k",
                lw=0.5,
            )
            if label_tasks and t.duration > 0:
                ax.text(
                    t.start + t.duration / 2,
                    row,
                    t.task,
                    ha="center",
                    va="center",
                    fontsize=6,
                    rotation=90 if t.duration < 30 else 0,
                    clip_on=True,
                )
    ax.set_yticks(range(len(lanes)), [name for name, _, _ in reversed(lanes)])
    ax.set_xlabel("time [s]")
    ax.set_title(title)
    ax.legend(
        handles=[Patch(color=c, label=m.value) for m, c in _COLORS.items()],
        loc="upper right",
        fontsize=8,
    )
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
