"""The thesis figures' files of a run directory, in the thesis's order (Figures 4.5-4.13):
rcvsim.review.figures draws them, rcvsim.review.run_figures makes a job of each, without
importing matplotlib."""

THESIS_FILES = ("fig4_05_path.png", "fig4_06_lateral_acceleration.png", "fig4_07_deviation.png", "fig4_08_ax.png",
                "fig4_09_steering.png", "fig4_10_vx.png", "fig4_11_heading.png", "fig4_12_vy.png",
                "fig4_13_yaw_rate.png")
