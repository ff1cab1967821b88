"""Pictures of the board: text (``ansi``) and an RGB image (``rgb_array``).

matplotlib is imported only when an image is drawn, with the Agg canvas (no window, no
pyplot state), so rendering works headless and in threads.
"""

from __future__ import annotations

import numpy as np

from caresser_gym.task.exercise import BOARD_COLS, BOARD_ROWS


def board_text(grid: np.ndarray, caption: str) -> str:
    """The (4, 5) grid as text; row 0 is the solution row, 0 an empty cell."""
    width = max(4, len(str(int(grid.max()))))
    rule = "+" + "+".join("-" * (width + 2) for _ in range(BOARD_COLS)) + "+"
    lines = [rule]
    for row in range(BOARD_ROWS):
        cells = [(str(int(v)) if v else ".").rjust(width) for v in grid[row]]
        lines.append("| " + " | ".join(cells) + " |")
        lines.append(
            "+"
            + "+".join(("=" if row == 0 else "-") * (width + 2) for _ in range(BOARD_COLS))
            + "+"
        )
    return "\n".join([*lines, caption]) + "\n"


def board_image(grid: np.ndarray, title: str, caption: str, *, dpi: int = 80) -> np.ndarray:
    """The (4, 5) grid drawn as an (H, W, 3) uint8 image."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    figure = Figure(figsize=(5, 4.6), dpi=dpi)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_axes((0.02, 0.12, 0.96, 0.78))
    axes.set_xlim(0, BOARD_COLS)
    axes.set_ylim(0, BOARD_ROWS)
    axes.set_axis_off()
    for row in range(BOARD_ROWS):
        for col in range(BOARD_COLS):
            value = int(grid[row, col])
            y = BOARD_ROWS - 1 - row
            face = "#e8f4e8" if row == 0 else "#f4f1ea"
            axes.add_patch(
                Rectangle((col + 0.05, y + 0.05), 0.9, 0.9, facecolor=face, edgecolor="#555555")
            )
            if value:
                token_color = "#2e7d32" if row == 0 else "#37474f"
                axes.add_patch(
                    Rectangle(
                        (col + 0.15, y + 0.2),
                        0.7,
                        0.6,
                        facecolor="white",
                        edgecolor=token_color,
                        linewidth=2,
                    )
                )
                axes.text(
                    col + 0.5,
                    y + 0.5,
                    str(value),
                    ha="center",
                    va="center",
                    fontsize=13,
                    color=token_color,
                )
    figure.text(0.5, 0.94, title, ha="center", va="center", fontsize=11)
    figure.text(0.5, 0.05, caption, ha="center", va="center", fontsize=10)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
