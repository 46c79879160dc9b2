"""Particle snapshots for ParaView/OVITO: VTK files (.vtu) per case with a .pvd time series.

Snapshots are asked for around a run (``with recording(SnapshotRequest(every, folder)):``)
and taken on the host between the engine's chunks of steps, only for a world whose count of
curve samples has passed the next multiple of ``every`` since the last chunk. Reading the
device arrays changes nothing the engine computes, and the chunk lengths stay as they are,
so a batch's results are bit-identical with and without snapshots (tested); with no request
nothing is read at all. A snapshot is therefore taken at the chunk end just after its sample
point (within a chunk: 200 steps on CPU, 1000 on CUDA); its file records the world's own
time and step.

Files are written with meshio (a maintained reader/writer of VTK's XML formats, also used
by the tests to read them back). Each particle is a VTK vertex with point data in SI units.
"""

from __future__ import annotations

import contextlib
import contextvars
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["SnapshotRequest", "recording", "active", "recorder_for", "Recorder", "read_series", "animate"]


@dataclass(frozen=True)
class SnapshotRequest:
    """Write a snapshot every ``every`` curve samples [-] (>= 1), per case, under ``folder``."""

    every: int
    folder: Path

    def __post_init__(self):
        if int(self.every) < 1:
            from .params import ParamError

            raise ParamError("snapshots", f"must be >= 1 sample points between snapshots; got {self.every}")


_current: contextvars.ContextVar[SnapshotRequest | None] = contextvars.ContextVar("gelsweep_snapshots", default=None)


@contextlib.contextmanager
def recording(request: SnapshotRequest | None) -> Iterator[None]:
    """Scenarios run inside take snapshots as ``request`` asks (None: none)."""
    token = _current.set(request)
    try:
        yield
    finally:
        _current.reset(token)


def active() -> SnapshotRequest | None:
    return _current.get()


def case_folder(folder: Path, case_id: str) -> Path:
    return Path(folder) / f"case_{case_id}"


class Recorder:
    """Takes one batch's snapshots: ``poll()`` between chunks, ``finish()`` after the run."""

    def __init__(self, request: SnapshotRequest, batch, case_ids: list[str], sample_count: Callable[[], np.ndarray]):
        self.req, self.batch, self.case_ids, self.sample_count = request, batch, list(case_ids), sample_count
        W = batch.world_count
        # snapshot j is due once sample j·every has been taken (the count exceeds it)
        self.next_count = np.ones(W, dtype=np.int64)
        self.frames: list[list[tuple[float, str]]] = [[] for _ in range(W)]
        self.last_step = np.full(W, -1, dtype=np.int64)
        for cid in self.case_ids:
            case_folder(request.folder, cid).mkdir(parents=True, exist_ok=True)

    def poll(self) -> None:
        counts = np.asarray(self.sample_count())
        due = np.nonzero(counts >= self.next_count)[0]
        if len(due):
            self._write(due, counts)
            every = int(self.req.every)
            self.next_count[due] = (counts[due] - 1) // every * every + every + 1

    def finish(self) -> None:
        """The state each world stopped in (if not just written), then the .pvd files."""
        counts = np.asarray(self.sample_count())
        steps = self.batch.state.world_step.numpy()
        self._write(np.nonzero(steps != self.last_step)[0], counts, final=True)
        for w, cid in enumerate(self.case_ids):
            write_pvd(case_folder(self.req.folder, cid) / "particles.pvd", self.frames[w])

    def _write(self, worlds, counts, final: bool = False) -> None:
        import meshio

        b = self.batch
        x, v = b.state.particle_x.numpy(), b.state.particle_v.numpy()
        r, om = b.state.particle_radius.numpy(), b.state.particle_w.numpy()
        f, fsum = b.state.particle_f.numpy(), b.state.particle_fsum.numpy()
        nc, act = b.state.particle_ncontact.numpy(), b.state.particle_active.numpy()
        t, steps = b.state.world_time.numpy(), b.state.world_step.numpy()
        for w in worlds:
            s0, n = int(b.model.np_world_particle_start[w]), int(b.model.np_world_particle_count[w])
            sel = np.arange(s0, s0 + n)[act[s0 : s0 + n] != 0]
            pts = np.zeros((len(sel), 3))
            pts[:, :2] = x[sel]
            vel = np.zeros((len(sel), 3))
            vel[:, :2] = v[sel]
            force = np.zeros((len(sel), 3))
            force[:, :2] = f[sel]
            mesh = meshio.Mesh(
                pts,
                [("vertex", np.arange(len(sel)).reshape(-1, 1))],
                point_data={
                    "radius_m": r[sel].astype(np.float64),
                    "velocity_m_per_s": vel,
                    "angular_velocity_rad_per_s": om[sel].astype(np.float64),
                    "contact_force_N": force,
                    "contact_force_magnitude_sum_N": fsum[sel].astype(np.float64),
                    "contacts": nc[sel].astype(np.int32),
                },
            )
            k = len(self.frames[w])
            name = f"particles_{k:05d}.vtu"
            meshio.write(case_folder(self.req.folder, self.case_ids[w]) / name, mesh, binary=True)
            self.frames[w].append((float(t[w]), name))
            self.last_step[w] = int(steps[w])


def recorder_for(batch, case_ids: list[str], sample_count: Callable[[], np.ndarray]) -> Recorder | None:
    """A recorder when a snapshot request is active, else None (no cost)."""
    req = active()
    return None if req is None else Recorder(req, batch, case_ids, sample_count)


def write_pvd(path: Path, frames: list[tuple[float, str]]) -> None:
    """ParaView's time-series collection: one DataSet per file, ``timestep`` the world's time [s]."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for time_s, name in frames:
        ET.SubElement(coll, "DataSet", timestep=repr(time_s), group="", part="0", file=name)
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="utf-8")


def read_series(pvd: Path) -> list[tuple[float, object]]:
    """(time [s], meshio.Mesh) for each file of a .pvd series."""
    import meshio

    pvd = Path(pvd)
    out = []
    for ds in ET.parse(pvd).getroot().iter("DataSet"):
        out.append((float(ds.get("timestep")), meshio.read(pvd.parent / ds.get("file"))))
    return out


def animate(pvd: Path, out: Path, fps: int = 10) -> Path:
    """An animation of one case's snapshots, discs coloured by their summed contact force [N].

    MP4 through ffmpeg when matplotlib finds it, else GIF (Pillow); returns the file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation
    from matplotlib.collections import EllipseCollection

    series = read_series(pvd)
    if not series:
        raise ValueError(f"{pvd}: no snapshots to animate")
    allx = np.concatenate([m.points[:, :2] for _, m in series])
    rmax = max(float(m.point_data["radius_m"].max()) for _, m in series if len(m.points))
    fmax = max(float(m.point_data["contact_force_magnitude_sum_N"].max()) for _, m in series if len(m.points)) or 1.0
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.set_aspect("equal")
    ax.set_xlim(allx[:, 0].min() - rmax, allx[:, 0].max() + rmax)
    ax.set_ylim(allx[:, 1].min() - rmax, allx[:, 1].max() + rmax)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    norm = matplotlib.colors.Normalize(0.0, fmax)
    fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax, label="summed contact force [N]")
    title = ax.set_title("")
    drawn = []

    def draw(k):
        t, m = series[k]
        d = 2 * m.point_data["radius_m"]
        for c in drawn:  # the discs change in number (trimmed, escaped): a new collection per frame
            c.remove()
        drawn[:] = [
            ax.add_collection(
                EllipseCollection(
                    d,
                    d,
                    np.zeros_like(d),
                    units="xy",
                    offsets=m.points[:, :2],
                    offset_transform=ax.transData,
                    array=m.point_data["contact_force_magnitude_sum_N"],
                    cmap="viridis",
                    norm=norm,
                )
            )
        ]
        title.set_text(f"t = {t:.4g} s")
        return drawn + [title]

    anim = animation.FuncAnimation(fig, draw, frames=len(series), blit=False)
    out = Path(out)
    if animation.writers.is_available("ffmpeg"):
        out = out.with_suffix(".mp4")
        anim.save(out, writer=animation.FFMpegWriter(fps=fps))
    else:
        out = out.with_suffix(".gif")
        anim.save(out, writer=animation.PillowWriter(fps=fps))
    plt.close(fig)
    return out
