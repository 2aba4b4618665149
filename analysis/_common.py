"""Shared helpers of the study analyses (loaded by path by mmauv_jax.studies.report)."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save(fig, path, title):
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
