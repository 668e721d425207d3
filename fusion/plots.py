"""Pictures of angular profiles (matplotlib, imported lazily, Agg backend).

* 1D (ring): the mean with a +-2 sigma band against azimuth, and the covariance image (paper
  Fig. 4).
* 2D (sphere): maps over azimuth x elevation of the mean, sigma and information (paper Fig. 5),
  interpolated from the nodes with the mesh's barycentric weights.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fusion.evidence import RcChoice
from fusion.profile import AngularProfile, Estimate

#: Largest ring whose dense covariance image is drawn.
MAX_DENSE_COVARIANCE = 2048



def save_figure(fig, path: str | Path, dpi: int = 100) -> Path:
    """Write a matplotlib figure as PNG with :func:`fusion.io.write_atomic` (whole or not at
    all, umask mode; a full disk is one ``ProfileFileError`` naming the file) and close it."""
    import io

    from fusion.io import write_atomic

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        _plt().close(fig)
    return write_atomic(path, buf.getvalue(), "plot")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def grid_directions(n_az: int = 360, n_el: int = 180) -> tuple[NDArray, NDArray, NDArray]:
    """Cell-centred azimuth x elevation grid.

    Returns
    -------
    az : (n_az,) radians in [0, 2 pi)
    el : (n_el,) radians in (-pi/2, pi/2)
    d : (n_el, n_az, 3) unit vectors
    """
    az = (np.arange(n_az) + 0.5) * 2 * np.pi / n_az
    el = -np.pi / 2 + (np.arange(n_el) + 0.5) * np.pi / n_el
    e, a = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
    return az, el, d


def interpolate(profile: AngularProfile, values: NDArray, d: NDArray) -> NDArray:
    """Barycentric interpolation of node values (N,) at directions d (..., 3)."""
    flat = d.reshape(-1, 3)
    idx, w = profile.mesh.barycentric(flat)
    return (values[idx] * w).sum(axis=1).reshape(d.shape[:-1])


def plot_ring(
    profile: AngularProfile,
    estimate: Estimate,
    path: str | Path,
    truth: Callable[[NDArray], NDArray] | None = None,
    component: int = 0,
    title: str = "",
) -> Path:
    """Paper Fig. 4: mean +-2 sigma around the ring, and the covariance image.

    Parameters
    ----------
    profile : AngularProfile
        On a ring mesh.
    estimate : Estimate
    path : path-like
        PNG to write.
    truth : callable, optional
        ``truth(directions (m, 3)) -> (m,)`` ground truth to overlay.
    component : int
        State component to draw.
    """
    plt = _plt()
    m = profile.mesh
    order = np.argsort(m.azimuth)
    az = np.degrees(m.azimuth[order])
    mu = estimate.mean[order, component]
    sg = estimate.sigma[order, component]
    dense = m.N * profile.n <= MAX_DENSE_COVARIANCE
    fig, axes = plt.subplots(1, 2 if dense else 1, figsize=(12 if dense else 7, 4.5), squeeze=False)
    ax = axes[0, 0]
    ax.fill_between(az, mu - 2 * sg, mu + 2 * sg, color="tab:blue", alpha=0.25, label="±2σ")
    ax.plot(az, mu, color="tab:blue", label="estimate")
    if truth is not None:
        ax.plot(az, truth(m.nodes[order]), "k--", lw=1, label="truth")
    obs_diag = profile.obs_data[profile.pattern.diag_pos[:, component, component]]
    seen = order[obs_diag[order] > 0]
    if seen.size:
        ax.plot(np.degrees(m.azimuth[seen]), estimate.mean[seen, component], "r.", ms=6,
                label="observed nodes")
    ax.set_xlabel("azimuth [deg]")
    ax.set_ylabel(profile.metadata.get("observable", "x"))
    ax.set_xlim(0, 360)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "angular profile")
    if dense:
        cov = np.linalg.inv(profile.Y.toarray())  # small ring only
        sel = order * profile.n + component
        im = axes[0, 1].imshow(cov[np.ix_(sel, sel)], cmap="viridis",
                               extent=(0, 360, 360, 0))
        axes[0, 1].set_title("covariance P = Y⁻¹")
        axes[0, 1].set_xlabel("azimuth [deg]")
        axes[0, 1].set_ylabel("azimuth [deg]")
        fig.colorbar(im, ax=axes[0, 1])
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_sphere_maps(
    entries: Mapping[str, tuple[AngularProfile, Estimate]] | Sequence,
    path: str | Path,
    truth: Callable[[NDArray], NDArray] | None = None,
    component: int = 0,
    sigma_max: float | None = None,
    title: str = "",
) -> Path:
    """Paper Fig. 5: mean, sigma and information over azimuth x elevation.

    Parameters
    ----------
    entries : mapping label -> (profile, estimate)
        One row of maps per entry (e.g. fused, air only, ground only).
    path : path-like
        PNG to write.
    truth : callable, optional
        ``truth(directions (m, 3)) -> (m,)``; adds a ground-truth column (evaluated at the mesh
        nodes and interpolated like the estimate).
    sigma_max : float, optional
        Upper limit of the sigma colour scale.

    The mean maps share one colour scale: the truth's range with a 10 % margin, or without a
    truth the first entry's range; a contribution that extrapolates far beyond it (a ground
    vehicle's own profile away from the horizon) saturates instead of flattening every map.
    """
    plt = _plt()
    items = list(entries.items()) if isinstance(entries, Mapping) else list(entries)
    _, _, d = grid_directions()
    ext = (0, 360, -90, 90)
    ncol = 3 + (truth is not None)
    fig, axes = plt.subplots(len(items), ncol, figsize=(4.2 * ncol, 2.6 * len(items) + 0.6),
                             squeeze=False)
    means = []
    for _label, (prof, est) in items:
        means.append(interpolate(prof, est.mean[:, component], d))
    truths = []
    if truth is not None:  # at the nodes, interpolated like the estimate (truth may be slow)
        truths = [interpolate(prof, np.asarray(truth(prof.mesh.nodes), dtype=float), d)
                  for _, (prof, _) in items]
    ref = truths[0] if truths else means[0]
    lo, hi = float(np.min(ref)), float(np.max(ref))
    if truths:
        pad = 0.1 * max(hi - lo, abs(hi), 1e-12)
        lo, hi = lo - pad, hi + pad
    for r, (label, (prof, est)) in enumerate(items):
        info = prof.data[prof.pattern.diag_pos[:, component, component]]
        maps = [
            (means[r], f"{label}: mean", "viridis", (lo, hi)),
            (interpolate(prof, est.sigma[:, component], d), f"{label}: sigma", "magma",
             (0, sigma_max)),
            (interpolate(prof, np.log10(info), d), f"{label}: log10 information", "cividis",
             (None, None)),
        ]
        if truths:
            maps.append((truths[r], "truth (at nodes)", "viridis", (lo, hi)))
        for c, (img, name, cmap, (vmin, vmax)) in enumerate(maps):
            ax = axes[r, c]
            im = ax.imshow(img, origin="lower", extent=ext, aspect="auto", cmap=cmap,
                           vmin=vmin, vmax=vmax)
            ax.set_title(name, fontsize=9)
            ax.set_xlabel("azimuth [deg]", fontsize=8)
            ax.set_ylabel("elevation [deg]", fontsize=8)
            fig.colorbar(im, ax=ax)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def plot_profile(
    profile: AngularProfile,
    estimate: Estimate,
    out_dir: str | Path,
    stem: str = "profile",
    truth: Callable[[NDArray], NDArray] | None = None,
) -> list[Path]:
    """Write the right picture(s) for a profile: ring plot or sphere maps, one per component.

    Returns
    -------
    list of Path
        The PNGs written.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for c in range(profile.n):
        suffix = f"_c{c}" if profile.n > 1 else ""
        if profile.mesh.kind == "ring":
            paths.append(plot_ring(profile, estimate, out_dir / f"{stem}{suffix}.png", truth, c))
        else:
            paths.append(plot_sphere_maps({stem: (profile, estimate)},
                                          out_dir / f"{stem}{suffix}_maps.png", truth, c))
    return paths


def plot_rc_evidence(choices: Mapping[str, RcChoice], path: str | Path) -> Path:
    """The restricted log evidence against rc for each profile, with the chosen rc.

    Parameters
    ----------
    choices : mapping of label -> :class:`~fusion.evidence.RcChoice`
        Results of :func:`fusion.choose_rc` (scalar rc: the x axis is rc; otherwise the scale
        on the profile's Rc).
    path : path-like
        PNG to write.

    Returns
    -------
    Path
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    floor = -50.0
    span: list[float] = []
    for label, c in choices.items():
        unit = float(c.rc) / c.scale if np.ndim(c.rc) == 0 else 1.0
        x = np.exp(c.grid_log_scale) * unit
        ok = np.isfinite(c.grid_relative)
        y = c.grid_relative - c.relative_log_evidence
        line = ax.plot(x[ok], y[ok], "o-", ms=3, label=label)[0]
        span += list(x[ok & (y > floor)])
        best = c.scale * unit
        ax.plot([best], [0.0], "*", ms=12, color=line.get_color())
        if np.isfinite(c.log_scale_sd):
            lo, hi = best * np.exp(-2 * c.log_scale_sd), best * np.exp(2 * c.log_scale_sd)
            ax.axvspan(lo, hi, color=line.get_color(), alpha=0.15)
    ax.set_xscale("log")
    ax.set_ylim(floor, 5.0)
    if span:
        ax.set_xlim(min(span) / 10.0, max(span) * 10.0)
    scalar = all(np.ndim(c.rc) == 0 for c in choices.values())
    ax.set_xlabel("rc" if scalar else "scale on Rc")
    ax.set_ylabel("log evidence - max (nats)")
    ax.set_title("Restricted evidence of the consistency noise (star: chosen, band: +-2 sd)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
